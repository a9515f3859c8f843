"""Probe cases of `quadfmu campaign`: specs and arguments that cannot run. Each must stop before
any case runs, with exit code 2 and an error naming the spec file (or the option), the axis or
field, the value and what is valid; never a traceback, never a recorded `failed` row.

The spec cases write their spec into TMP and then exec the real `quadfmu` console script (so
the exit code and the output are the command's own)."""
from probe import Case

NO_TB = r"^(?!.*Traceback)"
Q = ["quadfmu", "--fmu-dir", "{FMU_DIR}"]

SPEC = """
[campaign]
name = "probe"
t_stop = {t_stop}
h = {h}
{extra}
[[vary]]
name = "{axis}"
targets = {targets}
values = {values}
"""


def _spec_case(name, what, expect, *, targets='["controller.mu_*"]', values="[0.3]", axis="mu", extra="",
               args=(), spec_error=True, timeout=120.0, t_stop="1.0", h="0.001"):
    text = SPEC.format(extra=extra, axis=axis, targets=targets, values=values, t_stop=t_stop, h=h)
    code = f"""
spec = TMP / "probe.toml"
spec.write_text({text!r})
exe = Path(sys.executable).with_name("quadfmu")
argv = [str(exe), "--fmu-dir", str(FMU_DIR), "campaign", str(spec), "-o", str(TMP / "out"), *{list(args)!r}]
os.execv(str(exe), argv)
"""
    prefix = r".*error: campaign spec [^\n]*probe\.toml: " if spec_error else r".*error: "
    return Case(name, what, NO_TB + prefix + expect, code=code, exit_codes=[2], timeout=timeout)


CASES = [
    _spec_case("step_not_dividing_the_run", "h = 0.3 s with t_stop = 1 s (each case's run would refuse it)",
               r"\[campaign\] t_stop = 1 s, h = 0\.3 s: stop time 1 s is not a whole number of steps h = 0\.3 s",
               h="0.3"),
    _spec_case("step_too_small_for_memory", "h = 1e-9 s (each case's result would need 192 GB)",
               r"\[campaign\] t_stop = 1 s, h = 1e-09 s: .*more than the 2 GB limit: the valid range for this run "
               r"is h >= ", h="1e-9"),
    _spec_case("too_many_random_samples", "samples = 100000000 in random mode (drawn up front)",
               r"\[campaign\] samples = 100000000 is outside the valid range \(integers 1 \.\. 100000\)",
               extra='mode = "random"\nsamples = 100000000', values="[0.3, 0.4]"),
    _spec_case("negative_seed", "seed = -1 in random mode",
               r"\[campaign\] seed = -1 is outside the valid range \(integers 0 \.\. 2\*\*63 - 1\)",
               extra='mode = "random"\nsamples = 2\nseed = -1', values="[0.3, 0.4]"),
    _spec_case("unknown_target", "a target the controller FMU does not have (controller.nosuch_param)",
               r"\[\[vary\]\] #1 \('p'\) target 'controller\.nosuch_param': controller\.nosuch_param is not a "
               r"parameter of the controller FMU \(EventTriggeredController\.fmu\)",
               targets='["controller.nosuch_param"]', values="[1.0]", axis="p"),
    _spec_case("wrong_value_type", 'strings for a Real parameter (values = ["high", "low"] for mu_*)',
               r"\[\[vary\]\] #1 \('mu'\): value 'high' for controller\.mu_1 has type str; the FMU "
               r"parameter is Real, so it must be a number", values='["high", "low"]'),
    _spec_case("value_out_of_range", "mu = 1.5, outside (0, 1)",
               r"axis 'mu', case mu=1\.5: controller parameter mu_1 = 1\.5 is outside the valid range \(0, 1\)",
               values="[0.3, 1.5]"),
    _spec_case("combination_out_of_range", "mu = 0.6 with the default s1 = 5, s2 = 2 (needs s1 > s2/(1 - mu))",
               r"case mu=0\.6: controller parameter s1_1 = 5\.0 is outside the valid range \(s2/\(1 - mu\), inf\) "
               r"= \(5, inf\)", values="[0.3, 0.6]"),
    _spec_case("unknown_scheme", "scheme = 'PID'",
               r"axis 'scheme', case scheme='PID': controller parameter scheme = 'PID' is outside the valid range "
               r"\('FTCFB', 'CFB', 'DSC'\)", targets='["controller.scheme"]', values='["PID"]', axis="scheme"),
    _spec_case("unknown_base_parameter", "[base] with a name the plant FMU does not have",
               r"\[base\]: plant\.rho7 is not a parameter of the plant FMU \(QuadrotorPlant\.fmu\); close names: rho_",
               extra="[base]\nplant = { rho7 = 0.5 }\n"),
    _spec_case("misspelt_setting", "t_setle instead of t_settle",
               r"\[campaign\] has unknown key\(s\) 't_setle' \(did you mean 't_settle'\?\)", extra="t_setle = 0.5"),
    _spec_case("t_settle_after_stop", "t_settle = 2 s with t_stop = 1 s",
               r"\[campaign\] t_settle = 2\.0 s is outside the valid range \[0, t_stop\) = \[0, 1\)",
               extra="t_settle = 2.0"),
    _spec_case("unknown_metric", "metrics = ['max_error']",
               r"\[campaign\] metrics = \['max_error'\]: each must be one of \('max_abs_after'",
               extra='metrics = ["max_error"]'),
    Case("missing_spec", "a spec file that does not exist",
         NO_TB + r".*error: campaign spec nosuch\.toml: cannot be read \(FileNotFoundError: No such file or directory\)",
         argv=Q + ["campaign", "nosuch.toml"], exit_codes=[2]),
    Case("negative_workers", "--workers -1 (used to hang)",
         NO_TB + r".*argument --workers: '-1' is outside the valid range 1, 2, 3",
         argv=Q + ["campaign", "nosuch.toml", "--workers", "-1"], exit_codes=[2], timeout=30),
    Case("unknown_profile", "--profile nope",
         NO_TB + r".*argument --profile: invalid choice: 'nope' \(choose from 'paper', 'flight', 'x500', 'x500_exact'\)",
         argv=Q + ["campaign", "nosuch.toml", "--profile", "nope"], exit_codes=[2], timeout=30),
    Case("zero_max_cases", "--max-cases 0",
         NO_TB + r".*argument --max-cases: '0' is outside the valid range 1, 2, 3",
         argv=Q + ["campaign", "nosuch.toml", "--max-cases", "0"], exit_codes=[2], timeout=30),
    _spec_case("scheduler_unreachable", "--scheduler at an address where no scheduler listens",
               r"--scheduler 'tcp://127\.0\.0\.1:9': no dask scheduler answered within 10 s",
               args=("--scheduler", "tcp://127.0.0.1:9"), spec_error=False, timeout=60),
]
