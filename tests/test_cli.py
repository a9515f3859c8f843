"""The command line: Ctrl-C, --version, --verbose and the FMU log, the global --fmu-dir.

The misuse cases (bad values, files in the way, corrupt FMUs) are probe cases in
tests/probe_cases/cli.py; these are the behaviours a probe case cannot show (exit 0, timing,
signals, where each kind of output goes)."""
from __future__ import annotations

import importlib.metadata
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

import orchestration
from orchestration.cli import main
from orchestration.fmi.master import STOP, Interrupted, deferred_sigint, typed_parameters
from orchestration.study.results import read_csv
from orchestration.study.scenario import Scenario, run_closed_loop

QUADFMU = str(Path(sys.executable).with_name("quadfmu"))


def _sigint_as_from_a_terminal():
    """preexec_fn of a child that gets Ctrl-C: a pytest started in the background by a
    non-interactive shell ignores SIGINT, and its children would inherit that."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_version_is_the_package_version(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0
    assert capsys.readouterr().out.strip() == f"quadfmu {orchestration.__version__}"
    assert importlib.metadata.version("quadfmu") == orchestration.__version__


# --------------------------------------------------------------------------- Ctrl-C
@pytest.fixture
def python_sigint():
    """Python's own SIGINT handler in this process for the test, as in a terminal (a pytest
    started in the background by a non-interactive shell inherits SIGINT ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_first_sigint_sets_the_flag_and_is_raised_after_the_block(python_sigint):
    """A Ctrl-C that no master loop polled is not lost: KeyboardInterrupt once the block ends,
    and the default handler is back."""
    with pytest.raises(KeyboardInterrupt):
        with deferred_sigint() as stop:
            os.kill(os.getpid(), signal.SIGINT)
            assert stop.requested  # the handler only set the flag: we are still here
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert not STOP.requested


def test_a_ctrl_c_that_a_ctypes_callback_dropped_stops_the_next_run(python_sigint):
    """orchestration.sigint: KeyboardInterrupt raised inside a ctypes callback is dropped by
    ctypes (llvmlite's object-cache hook did so in CI, and the command ran to its end with exit
    0). The console script's handler records it, and the next run refuses to start."""
    import ctypes

    from orchestration import sigint

    sigint.install()
    try:
        assert signal.getsignal(signal.SIGINT) is sigint.handler
        compare = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_int))

        def cmp(a, b):
            os.kill(os.getpid(), signal.SIGINT)  # the handler raises here, inside the callback
            return a[0] - b[0]

        values = (ctypes.c_int * 2)(2, 1)
        ctypes.CDLL(None).qsort(values, 2, ctypes.sizeof(ctypes.c_int), compare(cmp))
        # still here: ctypes dropped the KeyboardInterrupt
        with pytest.raises(KeyboardInterrupt):
            with deferred_sigint():
                pytest.fail("the run started after a Ctrl-C")
        assert not sigint.take_pending()  # acted on once
    finally:
        sys.unraisablehook = sys.__unraisablehook__


def test_a_ctrl_c_during_an_import_is_recorded_and_acted_on_after_it(python_sigint, tmp_path, monkeypatch):
    """orchestration.sigint: raised inside an import, a KeyboardInterrupt can land in an extension
    module's initialisation (matplotlib's ft2font turned it into an ImportError, and the interpreter
    then aborted at exit, -6, in CI). The handler records a Ctrl-C that comes during an import, the
    import completes, and the next check stops the command; outside an import it raises at once."""
    from orchestration import sigint

    (tmp_path / "slow_module_for_sigint.py").write_text(
        "import os, signal\nos.kill(os.getpid(), signal.SIGINT)\nDONE = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    sigint.install()
    try:
        import slow_module_for_sigint  # noqa: F401  (the Ctrl-C comes in its top level)
        assert slow_module_for_sigint.DONE
        with pytest.raises(KeyboardInterrupt):
            with deferred_sigint():
                pytest.fail("the run started after a Ctrl-C")
        assert not sigint.take_pending()
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)
    finally:
        sys.modules.pop("slow_module_for_sigint", None)
        sigint.take_pending()
        sys.unraisablehook = sys.__unraisablehook__


def test_second_sigint_kills_the_process():
    code = ("import os, signal, time\nfrom orchestration.fmi.master import deferred_sigint\n"
            "with deferred_sigint():\n    os.kill(os.getpid(), signal.SIGINT)\n    print('first', flush=True)\n"
            "    os.kill(os.getpid(), signal.SIGINT)\n    time.sleep(10)\nprint('survived', flush=True)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=30,
                       preexec_fn=_sigint_as_from_a_terminal)
    assert p.returncode == -signal.SIGINT, (p.returncode, p.stderr)
    assert p.stdout.split() == ["first"]


@pytest.mark.fmu
def test_master_stops_after_the_step_in_which_sigint_arrived(fmu_dir, python_sigint):
    """The handler runs as soon as os.kill returns (in progress(50), after step 49); the loop
    records row 50, steps, polls the flag and raises Interrupted with rows 0..50."""
    h = 0.001

    def progress(done, total):
        if done == 50:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(Interrupted) as info:
        run_closed_loop(Scenario(t_stop=1.0, h=h), fmu_dir=fmu_dir, build_missing=False, progress=progress)
    e = info.value
    assert len(e.result) == 51 and e.time == pytest.approx(50 * h)
    assert list(e.result["time"]) == [k * h for k in range(51)]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler and not STOP.requested
    # the FMUs were freed cleanly: the same FMUs run again in this process
    assert len(run_closed_loop(Scenario(t_stop=0.01, h=h), fmu_dir=fmu_dir, build_missing=False)) == 11


@pytest.mark.fmu
def test_sigint_at_a_random_time_during_simulate(fmu_dir, tmp_path):
    """10 tries: SIGINT at a random instant of the event-triggered run. Each exits 130 within a
    second, keeps the rows recorded in result_partial.csv, leaves nothing under a final name
    and no temporary file, and never starts the time-triggered run."""
    # 20000 steps, 2 s of run or more, well past the largest delay (0.4 s): with 2000 steps a fresh
    # 2-core machine once finished the event-triggered run 0.2 s after its first progress line
    t_stop, h = 20.0, 0.001
    n_rows = int(round(t_stop / h)) + 1
    rng = random.Random()
    for attempt in range(10):
        out = tmp_path / f"try{attempt}"
        p = subprocess.Popen([QUADFMU, "--fmu-dir", str(fmu_dir), "simulate", "--stop-time", str(t_stop),
                              "--step", str(h), "--no-plots", "-o", str(out)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=_sigint_as_from_a_terminal)
        head = []
        for line in p.stderr:  # the first progress line: the run has started
            head.append(line)
            if "event-triggered:" in line:
                break
        delay = rng.uniform(0.0, 0.4)
        time.sleep(delay)
        t_signal = time.monotonic()
        p.send_signal(signal.SIGINT)
        stdout, rest = p.communicate(timeout=30)
        waited = time.monotonic() - t_signal
        err = "".join(head) + rest
        what = f"try {attempt}, SIGINT {delay:.3f} s after the first progress line:\n{err[-2000:]}"
        assert p.returncode == 130, what
        assert waited < 1.0, what
        assert "Traceback" not in err + stdout and "time-triggered" not in err, what
        assert re.search(rf"error: event-triggered run interrupted after t = [0-9.]+ s \((\d+) of {n_rows} rows "
                         r"recorded\); the rows recorded are in \S+/result_partial\.csv", err), what
        files = sorted(f.name for f in out.iterdir())
        assert files == ["result_partial.csv"], (files, what)  # no result.csv, no temporary file
        res = read_csv(out / "result_partial.csv")
        n = int(re.search(rf"\((\d+) of {n_rows}", err).group(1))
        assert 1 <= len(res) == n < n_rows, what
        assert list(res["time"]) == pytest.approx([k * h for k in range(n)], abs=1e-12)


def test_sigterm_during_simulate_is_a_ctrl_c(fmu_dir, tmp_path):
    """SIGTERM (a scheduler's or `kill`'s stop) takes the Ctrl-C path: the run stops after its step,
    the rows recorded are kept in result_partial.csv, no temporary file is left, exit 130."""
    out = tmp_path / "out"
    p = subprocess.Popen([QUADFMU, "--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "20", "--no-plots",
                          "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:
        if "event-triggered:" in line:
            break
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130 and "Traceback" not in err, err[-2000:]
    assert sorted(f.name for f in out.iterdir()) == ["result_partial.csv"]


def test_sigint_during_spread_stops_its_workers(fmu_dir, tmp_path):
    """Ctrl-C reaches the whole process group: spread's workers ignore it and the command stops
    them, so it ends within a few seconds with exit 130, no worker traceback, no process left and
    no result. At 0.5 s the command is still importing (the Ctrl-C is recorded and acted on before
    any run starts); at 3 s runs are under way. Before: the early one let every run finish and
    write spread.json, and each worker printed a KeyboardInterrupt traceback."""
    for delay in (0.5, 3.0):
        out = tmp_path / f"spread{delay}"
        p = subprocess.Popen([QUADFMU, "--fmu-dir", str(fmu_dir), "spread", "--profile", "flight", "--runs", "4",
                              "-o", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=_sigint_as_from_a_terminal, start_new_session=True)
        time.sleep(delay)
        t_signal = time.monotonic()
        os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=60)
        waited = time.monotonic() - t_signal
        assert p.returncode == 130 and "Traceback" not in err, (delay, err[-2000:])
        assert waited < 5.0, (delay, waited)
        assert not list(out.rglob("spread.json")), delay
        for _ in range(50):  # multiprocessing's resource tracker exits once it sees its parent gone
            left = subprocess.run(["pgrep", "-a", "-s", str(p.pid)], capture_output=True, text=True).stdout
            if not left:
                break
            time.sleep(0.1)
        assert left == "", (delay, left)


def test_sigint_while_the_command_starts(fmu_dir, tmp_path):
    """SIGINT at instants spread over the start of the command (the console script's imports,
    the parser, the first FMU instantiation: about 0.4 to 1 s on this machine): each try exits
    130 saying it was interrupted, with no traceback. Before orchestration.console, a Ctrl-C
    during the imports gave a traceback and death by SIGINT (exit -2). The first 0.2 s are left
    out: in them Python itself may still be importing `site`, and it ends with "Fatal Python error:
    init_import_site" whatever the script does (seen at 0.05 s)."""
    for k, delay in enumerate(np.linspace(0.2, 0.8, 7)):
        p = subprocess.Popen([QUADFMU, "--fmu-dir", str(fmu_dir), "simulate", "--no-plots", "-o", str(tmp_path / f"t{k}")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                             preexec_fn=_sigint_as_from_a_terminal)
        time.sleep(delay)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
        what = f"SIGINT {delay:.2f} s after the start:\n{err[-2000:]}"
        assert p.returncode == 130, what
        assert "interrupted" in err and "Traceback" not in err + out, what


# --------------------------------------------------------------------------- logging

@pytest.mark.fmu
def test_progress_on_stderr_and_table_on_stdout(fmu_dir, tmp_path, capsys):
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--stop-time", "0.05", "--trigger", "event",
                 "--no-plots", "-o", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    assert "event-triggered: 100% (50/50 steps" in cap.err and "transmissions" not in cap.err
    assert "transmissions, event-trig." in cap.out and "%" not in cap.out


def test_a_run_of_one_step_has_no_errors_after_settling(fmu_dir, tmp_path, capsys):
    """--stop-time = --step: one step, no sample in the error window; the table says "-" (it once
    ended in a TypeError traceback after writing the CSVs)."""
    assert main(["--fmu-dir", str(fmu_dir), "simulate", "--profile", "paper", "--stop-time", "0.001",
                 "--no-plots", "-o", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"max \|error\|, event-trig\.\s+(-\s+){5}-", out), out


@pytest.mark.fmu
@pytest.mark.parametrize("flag_position", ["global", "subcommand"])
def test_verbose_shows_the_fmu_log(fmu_dir, tmp_path, capsys, flag_position):
    args = ["simulate", "--stop-time", "0.01", "--trigger", "event", "--no-plots", "-o", str(tmp_path),
            "--set", "controller.mu_1=2"]
    assert main(["--fmu-dir", str(fmu_dir), *args]) == 2
    quiet = capsys.readouterr().err
    assert "quadfmu.fmu:" not in quiet and "recording" not in quiet
    verbose = ["-v", "--fmu-dir", str(fmu_dir), *args] if flag_position == "global" else \
        ["--fmu-dir", str(fmu_dir), *args, "--verbose"]
    assert main(verbose) == 2
    err = capsys.readouterr().err
    # what the controller FMU itself logged, through the 'quadfmu.fmu' logger
    assert re.search(r"quadfmu\.fmu: \[controller:\w+:\w*\] .*mu_1 = 2\.0 is outside the valid range", err, re.S), err
    assert "orchestration.fmi.master: 10 steps of h = 0.001 s" not in err  # refused before the loop
    assert "error: " in err


# --------------------------------------------------------------------------- --set values

@pytest.mark.fmu
def test_overrides_take_the_type_of_their_variable(fmu_dir):
    """What --set, a campaign spec or Python code passes is converted to the variable's FMI type
    from the modelDescription, or refused with the name, the value and the variable's description."""
    md = read_model_description(str(Path(fmu_dir) / "EventTriggeredController.fmu"))
    var = {v.name: v for v in md.modelVariables}
    got = typed_parameters("controller", var, {"mu_1": "0.25", "R_1": np.int64(1), "n1": np.float64(3.0),
                                               "internal_reference": "true", "scheme": "CFB"})
    assert got == {"mu_1": 0.25, "R_1": 1.0, "n1": 3, "internal_reference": True, "scheme": "CFB"}
    assert type(got["n1"]) is int and type(got["R_1"]) is float
    for bad, message in ((("mu_1", True), r"controller\.mu_1 = True is not a number"),
                         (("n1", "3.5"), r"controller\.n1 = '3\.5' is not an integer: .*1/2 < n < 1"),
                         (("n1", 2.0 ** 40), r"outside the range of an FMI Integer"),
                         (("internal_reference", 2), r"= 2 is not a Boolean \(true or false\)"),
                         (("v1_1", 0.0), r"controller\.v1_1 = 0\.0: .* output .*only parameters and inputs")):
        with pytest.raises(ValueError, match=message):
            typed_parameters("controller", var, dict([bad]))


def test_set_with_a_channel_wildcard():
    """--set NAME_*=V sets the six channels, as a campaign target does; the rest as written."""
    from orchestration.campaign.spec import _expand
    from orchestration.study.scenario import parse_overrides

    plant, controller = parse_overrides(["controller.mu_*=0.3", "controller.mu_2=0.1", "plant.rho_4=0.6"])
    assert controller == {"mu_1": 0.3, "mu_2": 0.1, "mu_3": 0.3, "mu_4": 0.3, "mu_5": 0.3, "mu_6": 0.3}
    assert plant == {"rho_4": 0.6}
    assert [n for _, n in _expand("controller.mu_*")] == list(controller)


# --------------------------------------------------------------------------- --fmu-dir

@pytest.mark.fmu
def test_export_ssp_uses_the_global_fmu_dir(fmu_dir, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a default of "fmus" would build into tmp_path/fmus
    assert main(["--fmu-dir", str(fmu_dir), "export-ssp", "-o", "x.ssp"]) == 0
    assert not (tmp_path / "fmus").exists()
    with zipfile.ZipFile(tmp_path / "x.ssp") as z:
        for name in ("QuadrotorPlant.fmu", "EventTriggeredController.fmu"):
            assert z.read(f"resources/{name}") == (Path(fmu_dir) / name).read_bytes()


@pytest.mark.fmu
def test_archives_of_different_profiles_do_not_overwrite_each_other(fmu_dir, tmp_path, monkeypatch):
    """Without -o, export-ssp names the archive after the profile (all but paper), so the
    paper's and the flight profile's archives sit side by side; each carries its own plant. They
    go to --fmu-dir, next to the FMUs, not to ./fmus."""
    monkeypatch.chdir(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    for name in ("QuadrotorPlant.fmu", "EventTriggeredController.fmu"):
        shutil.copy2(Path(fmu_dir) / name, mine / name)
    for profile in ("paper", "flight"):
        assert main(["--fmu-dir", str(mine), "export-ssp", "--profile", profile]) == 0
    assert not (tmp_path / "fmus").exists()
    names = sorted(p.name for p in mine.glob("*.ssp"))
    assert names == ["QuadrotorClosedLoop.ssp", "QuadrotorClosedLoop_flight.ssp"]
    ssd = {n: zipfile.ZipFile(mine / n).read("SystemStructure.ssd").decode() for n in names}
    assert 'name="actuation"' not in ssd["QuadrotorClosedLoop.ssp"]
    assert 'name="actuation"' in ssd["QuadrotorClosedLoop_flight.ssp"]
    assert main(["--fmu-dir", str(mine), "build-container"]) == 0  # the container too
    assert (mine / "QuadrotorClosedLoop.fmu").is_file() and not (tmp_path / "fmus").exists()
