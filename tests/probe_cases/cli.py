"""Probe cases of the quadfmu command line."""
from probe import Case

CASES = [
    Case("refused_parameter", "quadfmu simulate with a controller parameter outside its range",
         r"controller parameter mu_1 = 2\.0 is outside the valid range \(0, 1\)",
         argv=["quadfmu", "--fmu-dir", "{FMU_DIR}", "simulate", "--stop-time", "0.01", "--quiet",
               "--no-plots", "--set", "controller.mu_1=2", "-o", "{TMP}/out"], exit_codes=[2]),
]
