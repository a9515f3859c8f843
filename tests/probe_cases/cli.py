"""Probe cases of the quadfmu command line.

Every case also asserts that no traceback was printed: NO_TB is a negative look-ahead over the
whole output (the probe matches `expect` with re.S)."""
from probe import Case

NO_TB = r"^(?!.*Traceback)"
Q = ["quadfmu", "--fmu-dir", "{FMU_DIR}"]
SIM = Q + ["simulate", "--stop-time", "0.01", "--quiet", "--no-plots", "-o", "{TMP}/out"]

# Copies FMU_DIR to TMP/bad and corrupts the compressed modelDescription.xml of the plant. The
# stored source hash stays readable, so the FMU is not "stale" and is not silently rebuilt.
CORRUPT = """
import shutil, zipfile
bad = TMP / "bad"
shutil.copytree(FMU_DIR, bad)
fmu = bad / "QuadrotorPlant.fmu"
with zipfile.ZipFile(fmu) as z:
    info = z.getinfo("modelDescription.xml")
start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 10
data = bytearray(fmu.read_bytes())
data[start:start + 40] = b"\\xff" * 40
fmu.write_bytes(bytes(data))
from orchestration.cli import main
"""


def _refused_start_value(command: str, args: list, error: str) -> Case:
    """An archive command given a start value out of range: the core's error, and no file
    (args ends with the option that names the output)."""
    return Case(f"{command}_refused_value", f"quadfmu {' '.join(args[:-1])}",
                NO_TB + rf"(?=.*error: {error})(?=.*output: absent)", code=f"""
from orchestration.cli import main
out = TMP / "archive"
rc = main(["--fmu-dir", str(FMU_DIR), *{args!r}, str(out)])
print("output:", "written" if out.exists() else "absent")
sys.exit(rc)
""", exit_codes=[2])


CASES = [
    Case("refused_parameter", "quadfmu simulate with a controller parameter outside its range",
         NO_TB + r".*controller parameter mu_1 = 2\.0 is outside the valid range \(0, 1\)",
         argv=SIM + ["--set", "controller.mu_1=2"], exit_codes=[2]),
    Case("integer_parameter_fraction", "--set controller.n1=2.5 (n1 is an Integer)",
         NO_TB + r".*error: controller\.n1 = 2\.5 is not an integer: controller\.n1 is an Integer parameter"
         r" \(.*1/2 < n < 1\)", argv=SIM + ["--set", "controller.n1=2.5"], exit_codes=[2]),
    Case("real_parameter_text", "--set controller.mu_1=abc (not a number)",
         NO_TB + r".*error: controller\.mu_1 = 'abc' is not a number: controller\.mu_1 is a Real parameter"
         r" \(.*mu_i in \(0, 1\)", argv=SIM + ["--set", "controller.mu_1=abc"], exit_codes=[2]),
    Case("boolean_parameter_text", "--set controller.internal_reference=maybe",
         NO_TB + r".*controller\.internal_reference = 'maybe' is not a Boolean \(true or false\)",
         argv=SIM + ["--set", "controller.internal_reference=maybe"], exit_codes=[2]),
    Case("set_the_trigger", "--set controller.trigger=bogus (each mode's runs set it: --trigger chooses it)",
         NO_TB + r".*error: controller\.trigger = 'bogus' cannot be given with --set: --trigger chooses it",
         argv=SIM + ["--set", "controller.trigger=bogus"], exit_codes=[2]),
    Case("set_an_output", "--set controller.tau_T=1 (an output, not a parameter)",
         NO_TB + r".*controller\.tau_T = 1: .*Real output.*only parameters and inputs can be set",
         argv=SIM + ["--set", "controller.tau_T=1"], exit_codes=[2]),
    Case("refused_rotor_parameter", "quadfmu simulate --profile flight with a rotor effectiveness of 1.5",
         NO_TB + r".*plant parameter rho_r_1 = 1\.5 is outside the valid range \[0, 1\]",
         argv=SIM + ["--profile", "flight", "--set", "plant.rho_r_1=1.5"], exit_codes=[2]),
    Case("rotors_with_channel_form", "quadfmu simulate --profile flight --plant-form channel",
         NO_TB + r".*form = 'channel' cannot be combined with actuation = 'rotors'",
         argv=SIM + ["--profile", "flight", "--plant-form", "channel"], exit_codes=[2]),
    Case("simulate_output_is_a_file", "quadfmu simulate -o <an existing file>",
         NO_TB + r".*argument --output/-o: '[^']*QuadrotorPlant\.fmu' exists and is not a folder; give a folder",
         argv=Q + ["simulate", "--quiet", "-o", "{FMU_DIR}/QuadrotorPlant.fmu"], exit_codes=[2]),
    Case("reproduce_output_is_a_file", "quadfmu reproduce -o <an existing file>",
         NO_TB + r".*argument --output/-o: '[^']*QuadrotorPlant\.fmu' exists and is not a folder",
         argv=Q + ["reproduce", "--quiet", "-o", "{FMU_DIR}/QuadrotorPlant.fmu"], exit_codes=[2]),
    Case("campaign_output_is_a_file", "quadfmu campaign SPEC -o <an existing file>",
         NO_TB + r".*argument --output/-o: '[^']*QuadrotorPlant\.fmu' exists and is not a folder",
         argv=Q + ["campaign", "spec.toml", "-o", "{FMU_DIR}/QuadrotorPlant.fmu"], exit_codes=[2]),
    Case("campaign_default_output_is_a_file", "quadfmu campaign SPEC when campaigns_out is a file",
         NO_TB + r".*error: --output/-o: 'campaigns_out/throughput': its parent 'campaigns_out' exists "
         r"and is not a folder",
         code="""
from orchestration.cli import main
(Path.cwd() / "campaigns_out").write_text("not a folder")
spec = Path(os.environ["QUADFMU_PROBE_ROOT"]) / "campaigns" / "throughput.toml"  # the checkout's, not site-packages'
sys.exit(main(["--fmu-dir", str(FMU_DIR), "campaign", str(spec), "--quiet"]))
""", exit_codes=[2]),
    Case("step_zero", "quadfmu simulate --step 0",
         NO_TB + r".*argument --step: '0' is outside the valid range \(0, inf\)",
         argv=Q + ["simulate", "--step", "0", "-o", "{TMP}/out"], exit_codes=[2]),
    Case("step_too_small", "quadfmu simulate --step 1e-6 (20 million steps to preallocate)",
         NO_TB + r".*error: step h = 1e-06 s over 20 s is 20000000 steps; .* GB limit: the valid range "
         r"for this run is h >= [0-9.e-]+ s",
         argv=Q + ["simulate", "--step", "1e-6", "--quiet", "--no-plots", "-o", "{TMP}/out"], exit_codes=[2],
         timeout=60),
    Case("step_not_dividing", "quadfmu simulate --stop-time 1 --step 0.3",
         NO_TB + r".*error: stop time 1 s is not a whole number of steps h = 0\.3 s from t0 = 0 s: "
         r"the valid stop times are t0 \+ k h, k >= 1, e\.g\. 0\.9 s",
         argv=Q + ["simulate", "--stop-time", "1", "--step", "0.3", "--quiet", "-o", "{TMP}/out"], exit_codes=[2]),
    # at h = 5 ms the event-triggered run tips over at t = 0.06 s, the time-triggered one only at 0.065 s
    Case("event_run_diverges", "the event-triggered run diverges; the time-triggered one must still report",
         # stdout (the table) and stderr (the errors) are joined, so each part is a look-ahead
         NO_TB + r"(?=.*error: event-triggered run stopped at t = 0\.06 s: plant\.theta = .* \(\|plant\.theta\| "
         r"<= 1\.5708\); the 13 rows .*/result_partial\.csv)"
         r"(?=.*transmissions, time-trig\.\s+12\s+12\s+12\s+12\s+12\s+12)"
         r"(?!.*transmissions, event-trig\.)"
         r"(?=.*error: the event-triggered run failed \(above\); the table shows the time-triggered run only)",
         argv=Q + ["simulate", "--profile", "paper", "--step", "0.005", "--stop-time", "0.06", "--quiet",
                   "--no-plots", "-o", "{TMP}/out"], exit_codes=[1]),
    Case("corrupt_fmu_simulate", "quadfmu simulate with a corrupt QuadrotorPlant.fmu in --fmu-dir",
         NO_TB + r".*error: FMU file \S*/bad/QuadrotorPlant\.fmu of component 'plant' is not a readable FMU "
         r"\(truncated or corrupt\? rebuild it\)",
         code=CORRUPT + """
sys.exit(main(["--fmu-dir", str(bad), "simulate", "--stop-time", "0.01", "--quiet", "--no-plots",
               "-o", str(TMP / "out")]))
""", exit_codes=[2]),
    Case("corrupt_fmu_export_ssp", "quadfmu --fmu-dir DIR export-ssp, DIR holding a corrupt FMU: DIR is used",
         NO_TB + r".*error: FMU file \S*/bad/QuadrotorPlant\.fmu of component 'plant' is not a readable FMU",
         code=CORRUPT + """
sys.exit(main(["--fmu-dir", str(bad), "export-ssp", "-o", str(TMP / "x.ssp")]))
""", exit_codes=[2]),
    Case("corrupt_fmu_campaign", "quadfmu --fmu-dir DIR campaign SPEC, DIR holding a corrupt FMU (a traceback before)",
         NO_TB + r".*error: FMU file \S*/bad/QuadrotorPlant\.fmu of component 'plant' is not a readable FMU",
         code=CORRUPT + """
sys.exit(main(["--fmu-dir", str(bad), "campaign", str(Path(os.environ["QUADFMU_PROBE_ROOT"]) / "campaigns" / "rho_severity.toml"), "--max-cases", "1",
               "-o", str(TMP / "out")]))
""", exit_codes=[2]),
    _refused_start_value("export_ssp", ["export-ssp", "--profile", "flight", "--set", "controller.mu_1=5", "-o"],
                         r"controller parameter mu_1 = 5\.0 is outside the valid range \(0, 1\)"),
    _refused_start_value("build_container", ["build-container", "--profile", "flight", "--set", "plant.rho_r_1=1.5",
                                             "--dest"],
                         r"plant parameter rho_r_1 = 1\.5 is outside the valid range \[0, 1\]"),
    Case("archive_without_reference", "quadfmu export-ssp --set controller.internal_reference=false",
         NO_TB + r".*error: controller\.internal_reference = false: the archive has no reference source",
         argv=Q + ["export-ssp", "--set", "controller.internal_reference=false", "-o", "{TMP}/x.ssp"],
         exit_codes=[2]),
    Case("build_container_bad_step", "quadfmu build-container --step 0",
         NO_TB + r".*error: step h = 0\.0 s is outside the valid range \(0, inf\)",
         argv=Q + ["build-container", "--step", "0", "--dest", "{TMP}/c.fmu"], exit_codes=[2]),
    Case("rotor_profile_step_inf", "quadfmu build-container --profile x500 --step inf (its plant's substeps "
         "come from h: an OverflowError traceback before)",
         NO_TB + r".*error: step h = inf s is outside the valid range \(0, inf\)",
         argv=Q + ["build-container", "--profile", "x500", "--step", "inf", "--dest", "{TMP}/c.fmu"], exit_codes=[2]),
    Case("rotor_profile_step_huge", "quadfmu export-ssp --profile flight --step 1e300 (2**31 substeps and more)",
         NO_TB + r".*error: step h = 1e\+300 s is outside the valid range of the flight profile, \(0, 2\.14748e\+06\] s",
         argv=Q + ["export-ssp", "--profile", "flight", "--step", "1e300", "-o", "{TMP}/c.ssp"], exit_codes=[2]),
    Case("build_container_dest_is_a_folder", "quadfmu build-container --dest EXISTING_FOLDER (before: exit 1 "
         "after the whole build, naming a temporary file)",
         NO_TB + r".*error: argument --dest: '\S*' is an existing folder; give the path of a file",
         argv=Q + ["build-container", "--dest", "{TMP}"], exit_codes=[2]),
    Case("export_ssp_under_a_file", "quadfmu export-ssp -o FILE/x.ssp (a parent that is a file)",
         NO_TB + r".*error: argument --output/-o: '\S*/x\.ssp': its parent '\S*' exists and is not a folder",
         code="""
(TMP / "afile").write_text("")
from orchestration.cli import main
sys.exit(main(["--fmu-dir", str(FMU_DIR), "export-ssp", "-o", str(TMP / "afile" / "x.ssp")]))
""", exit_codes=[2]),
    Case("build_container_without_the_toolbox", "quadfmu build-container where fmu-manipulation-toolbox is not "
         "installed (pip install . has no interop extra; a RuntimeError traceback before)",
         NO_TB + r".*error: building the container needs fmu-manipulation-toolbox 2\.0, which the project's "
         r"interop extra installs",
         code="""
sys.modules["fmu_manipulation_toolbox"] = None  # what an environment without the extra gives the import
from orchestration.cli import main
sys.exit(main(["--fmu-dir", str(FMU_DIR), "build-container", "--dest", str(TMP / "c.fmu")]))
""", exit_codes=[1]),
    Case("truncated_fmu_python_api", "master.run on a truncated FMU file",
         r"FmuFileError: FMU file \S*/t\.fmu of component 'plant' is not a readable FMU \(truncated or corrupt\? "
         r"rebuild it\): zipfile\.BadZipFile",
         code="""
from orchestration.fmi.master import Component, run
data = (FMU_DIR / "QuadrotorPlant.fmu").read_bytes()
(TMP / "t.fmu").write_bytes(data[: len(data) // 2])
run([Component("plant", str(TMP / "t.fmu"))], [], t_stop=0.01, h=0.001)
"""),
    Case("missing_fmu_python_api", "master.run on an FMU path that does not exist",
         r"FmuFileError: FMU file \S*/none\.fmu of component 'plant' does not exist",
         code="""
from orchestration.fmi.master import Component, run
run([Component("plant", str(TMP / "none.fmu"))], [], t_stop=0.01, h=0.001)
"""),
    Case("spread_bad_eps", "quadfmu spread --eps nan",
         NO_TB + r".*argument --eps: 'nan' is outside the valid range \[0, inf\)",
         argv=Q + ["spread", "--eps", "nan", "-o", "{TMP}/sp"], exit_codes=[2]),
    Case("spread_zero_runs", "quadfmu spread --runs 0",
         NO_TB + r".*argument --runs: '0' is outside the valid range 1, 2, 3",
         argv=Q + ["spread", "--runs", "0", "-o", "{TMP}/sp"], exit_codes=[2]),
]
