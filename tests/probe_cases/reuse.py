"""Probe cases of reuse in one process: plain fmpy loops, and the reuse benchmark's inputs."""
from probe import Case

NO_TB = r"^(?!.*Traceback)"

# A script that runs each FMU three times with plain fmpy, as scripts do, then names a file that
# does not exist. Before the fmubuild-3 shim the second call died with SIGSEGV.
PLAIN_LOOP = """
import fmpy
n = 0
for name in ("QuadrotorPlant", "EventTriggeredController"):
    for _ in range(3):
        assert len(fmpy.simulate_fmu(str(FMU_DIR / f"{name}.fmu"), stop_time=0.01, output_interval=0.001)) == 11
        n += 1
print(f"{n} plain simulate_fmu runs ok", flush=True)
fmpy.simulate_fmu(str(TMP / "Missing.fmu"))
"""

CASES = [
    Case("plain_simulate_fmu_loop", "fmpy.simulate_fmu of each FMU three times in one script, then a missing file",
         r"6 plain simulate_fmu runs ok.*(FileNotFoundError|No such file).*Missing\.fmu",
         code=PLAIN_LOOP, exit_codes=[1]),
    Case("bench_reuse_too_few_calls", "quadfmu bench-reuse --calls 5 (too few runs for a slope)",
         NO_TB + r".*argument --calls: '5' is outside the valid range 12, 13, \.\.\.",
         argv=["quadfmu", "--fmu-dir", "{FMU_DIR}", "bench-reuse", "--calls", "5"], exit_codes=[2]),
    Case("bench_reuse_cycles_text", "quadfmu bench-reuse --cycles many",
         NO_TB + r".*argument --cycles: 'many' is not an integer; valid range 12, 13, \.\.\.",
         argv=["quadfmu", "--fmu-dir", "{FMU_DIR}", "bench-reuse", "--cycles", "many"], exit_codes=[2]),
    Case("measure_reuse_missing_fmu", "orchestration.fmi.reuse.measure_reuse on an FMU path that does not exist",
         r"FileNotFoundError: fmu_paths: '.*/nothing\.fmu' is not an FMU file",
         code="from orchestration.fmi.reuse import measure_reuse\nmeasure_reuse([TMP / 'nothing.fmu'])",
         exit_codes=[1]),
    Case("measure_reuse_zero_calls", "orchestration.fmi.reuse.measure_reuse(calls=0)",
         r"ValueError: calls = 0 is outside the valid range: an integer >= 12",
         code="from orchestration.fmi.reuse import measure_reuse\n"
              "measure_reuse([FMU_DIR / 'QuadrotorPlant.fmu'], calls=0)", exit_codes=[1]),
]
