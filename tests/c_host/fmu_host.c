/*
 * fmu_host.c -- a minimal FMI 2.0 co-simulation host in C, for running a pythonfmu FMU
 * (here: EventTriggeredController) the way a C tool such as Simulink would: from C,
 * with no Python process around it.
 *
 * The FMU's binaries/linux64/<model>.so does NOT link libpython (no NEEDED entry); it
 * expects the host to have the Python C-API symbols in the global symbol scope. This host
 * provides them by dlopen()ing libpython with RTLD_GLOBAL *before* it loads the FMU (pass
 * the path as LIBPYTHON), or relies on LD_PRELOAD / a host linked with -lpython3.11
 * (pass "-" as LIBPYTHON). The embedded interpreter is started by the FMU itself
 * (Py_Initialize inside fmi2Instantiate) and must find the standard library
 * (PYTHONHOME) and numpy (PYTHONPATH): see tests/test_c_host.py and examples/README.md.
 *
 * Build (headers shipped with fmpy):
 *   cc -std=c99 -O1 -I"$(python -c 'import fmpy,os;print(os.path.join(os.path.dirname(fmpy.__file__),"c-code"))')" \
 *      tests/c_host/fmu_host.c -o fmu_host -ldl
 *
 * Usage:
 *   fmu_host SO GUID RESOURCE_URI LIBPYTHON VR_BOOL_TRUE N H [-i VR VALUE]... [-o VR]...
 *     SO            path of the unzipped FMU's binaries/linux64/<modelIdentifier>.so
 *     GUID          the guid attribute of modelDescription.xml
 *     RESOURCE_URI  file:// URI of the unzipped FMU's resources folder
 *     LIBPYTHON     path of libpython3.X.so to dlopen with RTLD_GLOBAL, or "-" for none
 *     VR_BOOL_TRUE  value reference of a Boolean parameter to set to true before
 *                   initialization (internal_reference), or -1 for none
 *     N, H          number of communication steps and step size, from t = 0
 *     -i VR VALUE   a Real input (or parameter), set in initialization mode and before
 *                   every step (constant inputs)
 *     -o VR         a Real output printed at every communication point
 *
 * Output on stdout, one line per communication point t_k = k*H, k = 0..N-1, read after
 * the inputs are set and before fmi2DoStep(t_k, H):
 *   OUT k t_k y_1 ... y_m        (all with %.17g, so they round-trip exactly)
 * and finally "DONE". The FMU's log messages go to stderr. Exit code 0 on success,
 * 1 on a failed FMI call, 2 on a usage error, 3 if a library cannot be loaded.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2FunctionTypes.h"

#define MAX_VARS 256

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    (void)env;
    /* pythonfmu passes category NULL with fatal Python exceptions */
    fprintf(stderr, "[%s:%d:%s] ", instance ? instance : "?", (int)status, category ? category : "");
    if (message) {
        va_list ap;
        va_start(ap, message);
        vfprintf(stderr, message, ap);
        va_end(ap);
    }
    fputc('\n', stderr);
}

static void *load(void *lib, const char *name)
{
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "fmu_host: symbol %s not found: %s\n", name, dlerror());
        exit(3);
    }
    return f;
}

#define CHECK(call, what)                                                           \
    do {                                                                            \
        fmi2Status s_ = (call);                                                     \
        if (s_ > fmi2Warning) {                                                     \
            fprintf(stderr, "fmu_host: %s failed with status %d\n", what, (int)s_); \
            return 1;                                                               \
        }                                                                           \
    } while (0)

int main(int argc, char **argv)
{
    if (argc < 8) {
        fprintf(stderr, "usage: %s SO GUID RESOURCE_URI LIBPYTHON VR_BOOL_TRUE N H "
                        "[-i VR VALUE]... [-o VR]...\n", argv[0]);
        return 2;
    }
    const char *so_path = argv[1], *guid = argv[2], *resources = argv[3], *libpython = argv[4];
    long vr_bool = strtol(argv[5], NULL, 10);
    long n_steps = strtol(argv[6], NULL, 10);
    double h = strtod(argv[7], NULL);

    fmi2ValueReference in_vr[MAX_VARS], out_vr[MAX_VARS];
    fmi2Real in_val[MAX_VARS], out_val[MAX_VARS];
    size_t n_in = 0, n_out = 0;
    for (int a = 8; a < argc; a++) {
        if (!strcmp(argv[a], "-i") && a + 2 < argc && n_in < MAX_VARS) {
            in_vr[n_in] = (fmi2ValueReference)strtoul(argv[a + 1], NULL, 10);
            in_val[n_in++] = strtod(argv[a + 2], NULL);
            a += 2;
        } else if (!strcmp(argv[a], "-o") && a + 1 < argc && n_out < MAX_VARS) {
            out_vr[n_out++] = (fmi2ValueReference)strtoul(argv[a + 1], NULL, 10);
            a += 1;
        } else {
            fprintf(stderr, "fmu_host: bad argument %s\n", argv[a]);
            return 2;
        }
    }

    /* 1. the Python C-API into the global scope, then the FMU */
    if (strcmp(libpython, "-") != 0) {
        if (!dlopen(libpython, RTLD_NOW | RTLD_GLOBAL)) {
            fprintf(stderr, "fmu_host: cannot load %s: %s\n", libpython, dlerror());
            return 3;
        }
    }
    void *lib = dlopen(so_path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_host: cannot load %s: %s\n", so_path, dlerror());
        return 3;
    }

    fmi2InstantiateTYPE *instantiate = (fmi2InstantiateTYPE *)load(lib, "fmi2Instantiate");
    fmi2SetupExperimentTYPE *setup = (fmi2SetupExperimentTYPE *)load(lib, "fmi2SetupExperiment");
    fmi2EnterInitializationModeTYPE *enter_init =
        (fmi2EnterInitializationModeTYPE *)load(lib, "fmi2EnterInitializationMode");
    fmi2ExitInitializationModeTYPE *exit_init =
        (fmi2ExitInitializationModeTYPE *)load(lib, "fmi2ExitInitializationMode");
    fmi2SetRealTYPE *set_real = (fmi2SetRealTYPE *)load(lib, "fmi2SetReal");
    fmi2GetRealTYPE *get_real = (fmi2GetRealTYPE *)load(lib, "fmi2GetReal");
    fmi2SetBooleanTYPE *set_bool = (fmi2SetBooleanTYPE *)load(lib, "fmi2SetBoolean");
    fmi2DoStepTYPE *do_step = (fmi2DoStepTYPE *)load(lib, "fmi2DoStep");
    fmi2TerminateTYPE *terminate = (fmi2TerminateTYPE *)load(lib, "fmi2Terminate");
    fmi2FreeInstanceTYPE *free_instance = (fmi2FreeInstanceTYPE *)load(lib, "fmi2FreeInstance");

    /* 2. instantiate (this starts the embedded interpreter and imports resources/<model>.py) */
    static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    fmi2Component c = instantiate("c_host", fmi2CoSimulation, guid, resources, &callbacks,
                                  fmi2False, fmi2True);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        return 1;
    }

    /* 3. experiment, parameters, initialization */
    CHECK(setup(c, fmi2False, 0.0, 0.0, fmi2True, n_steps * h), "fmi2SetupExperiment");
    if (vr_bool >= 0) {
        fmi2ValueReference vr = (fmi2ValueReference)vr_bool;
        fmi2Boolean on = fmi2True;
        CHECK(set_bool(c, &vr, 1, &on), "fmi2SetBoolean");
    }
    CHECK(enter_init(c), "fmi2EnterInitializationMode");
    if (n_in) CHECK(set_real(c, in_vr, n_in, in_val), "fmi2SetReal (init)");
    CHECK(exit_init(c), "fmi2ExitInitializationMode");

    /* 4. steps: set inputs, read outputs at t_k, step to t_k + h */
    for (long k = 0; k < n_steps; k++) {
        double t = k * h;
        if (n_in) CHECK(set_real(c, in_vr, n_in, in_val), "fmi2SetReal");
        if (n_out) CHECK(get_real(c, out_vr, n_out, out_val), "fmi2GetReal");
        printf("OUT %ld %.17g", k, t);
        for (size_t j = 0; j < n_out; j++) printf(" %.17g", out_val[j]);
        putchar('\n');
        CHECK(do_step(c, t, h, fmi2True), "fmi2DoStep");
    }

    /* 5. terminate, free */
    CHECK(terminate(c), "fmi2Terminate");
    free_instance(c);
    printf("DONE\n");
    fflush(stdout);
    fflush(stderr);
    /* pythonfmu 0.7.0's exit-time finalizer (finalizePythonInterpreter, a library
     * destructor) reads an object the C++ static destructors have already deleted
     * (valgrind: "Invalid read of size 4 ... in finalizePythonInterpreter"). With libpython
     * preloaded or linked this aborts the process at exit ("free(): corrupted unsorted
     * chunks" in libgfortran's destructor, loaded by numpy); with libpython dlopen()ed it
     * happens to pass. All results are out by now, so leave without running library
     * destructors, unless FMU_HOST_NORMAL_EXIT is set (to reproduce the abort). */
    if (getenv("FMU_HOST_NORMAL_EXIT")) return 0;
    _exit(0);
}
