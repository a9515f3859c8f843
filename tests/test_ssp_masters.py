"""The closed loop as an SSP archive, run by three masters: ours (Jacobi), fmpy's SSP master
and libcosim.

All three run the same FMUs in the same process with the same arithmetic, so the plant
trajectories must agree bitwise once each master's conventions are reproduced in ours:
- libcosim keeps an integer-nanosecond clock and passes dt_k = t_{k+1} - t_k in doubles;
- fmpy starts every connection at 0.0, does no initial propagation, and accumulates its
  clock as t += h.
Those conventions are the only differences. Without emulating the clock, ours and libcosim
differ by the last-bit differences of dt, amplified by the loop. We measured 3.3e-11 over
0.5 s; the test allows 1e-8.
"""
from __future__ import annotations

import numpy as np
import pytest

from orchestration.fmi import fmuinstance
from orchestration.fmi import master as master_mod
from orchestration.interop import ssp
from orchestration.study.scenario import STATES

pytestmark = pytest.mark.fmu

H = 0.001
T = 0.5
PLANT = [f"plant.{s}" for s in STATES]


@pytest.fixture(scope="module")
def ssp_file(fmu_dir, tmp_path_factory):
    return ssp.export_ssp(tmp_path_factory.mktemp("ssp") / "QuadrotorClosedLoop.ssp",
                          fmu_dir=fmu_dir, t_stop=T, h=H, build_missing=False)


@pytest.fixture(scope="module")
def ours(ssp_file):
    return ssp.run_ssp(ssp_file, coupling="jacobi", record=PLANT)


def _max_diff(a, b) -> float:
    return max(float(np.max(np.abs(a[n] - b[n]))) for n in PLANT)


def _bitwise(a, b) -> bool:
    return all(np.array_equal(a[n], b[n]) for n in PLANT)


def test_export_reads_back(ssp_file):
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(ssp_file))  # validates SystemStructure.ssd against the SSP 1.0 schema
    system = ssp.read_ssp(ssp_file)
    assert [c.name for c in system.components] == ["controller", "plant"]
    params = {c.name: c.parameters for c in system.components}
    assert params["plant"]["form"] == "channel"
    assert params["controller"]["internal_reference"] is True
    assert len(system.connections) == 19
    assert (system.start_time, system.stop_time, system.step_size) == (0.0, T, H)


def test_libcosim_matches_ours_bitwise_on_its_clock(ssp_file, monkeypatch):
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed (pip install '.[interop]')")
    lc = ssp.run_libcosim_ssp(ssp_file)
    assert len(lc) == int(round(T / H)) + 1 and lc["time"][0] == 0.0

    ours_plain = ssp.run_ssp(ssp_file, coupling="jacobi", record=PLANT)
    assert _max_diff(ours_plain, lc) < 1e-8  # measured 3.3e-11: dt differs in its last bit

    step = fmuinstance.FmuInstance.do_step
    ns = round(H * 1e9)

    def libcosim_clock(self, t, dt):
        k = round(t / H)
        a, b = (k * ns) / 1e9, ((k + 1) * ns) / 1e9
        return step(self, a, b - a)

    monkeypatch.setattr(fmuinstance.FmuInstance, "do_step", libcosim_clock)
    ours_ns = ssp.run_ssp(ssp_file, coupling="jacobi", record=PLANT)
    assert _bitwise(ours_ns, lc), f"max difference {_max_diff(ours_ns, lc):.3g}"


def test_fmpy_matches_ours_bitwise_with_its_conventions(ssp_file, monkeypatch):
    fm = ssp.run_fmpy_ssp(ssp_file)
    n = int(round(T / H))
    assert len(fm) == n and fm["time"][0] == H  # fmpy never records t0

    FI = fmuinstance.FmuInstance
    exit_init, set_vrs, do_step = FI.exit_init, FI.set_vrs, FI.do_step

    def fmpy_exit_init(self):
        exit_init(self)
        self._zero_next, self._clock = True, 0.0

    def fmpy_set_vrs(self, vrs, values):  # fmpy: every connection is 0.0 in the first step
        if getattr(self, "_zero_next", False):
            self._zero_next = False
            values = [0.0] * len(values)
        return set_vrs(self, vrs, values)

    def fmpy_clock(self, t, dt):  # fmpy: time += step_size
        t_acc, self._clock = self._clock, self._clock + dt
        return do_step(self, t_acc, dt)

    monkeypatch.setattr(FI, "exit_init", fmpy_exit_init)
    monkeypatch.setattr(FI, "set_vrs", fmpy_set_vrs)
    monkeypatch.setattr(FI, "do_step", fmpy_clock)
    monkeypatch.setattr(master_mod, "_propagate_initial_values", lambda *a, **k: None)
    emulated = ssp.run_ssp(ssp_file, coupling="jacobi", record=PLANT)[1:]
    assert _bitwise(emulated, fm), f"max difference {_max_diff(emulated, fm):.3g}"


def test_fmpy_without_the_parameter_workaround_cannot_set_form(ssp_file):
    with pytest.raises(Exception, match="Unsupported type: String"):
        ssp.run_fmpy_ssp(ssp_file, t_stop=10 * H, patch_set_value=False)


def test_gauss_seidel_differs_from_jacobi_after_the_first_step(ssp_file, ours):
    gs = ssp.run_ssp(ssp_file, coupling="gauss-seidel", record=PLANT)
    # both feed u(t0, x0) to the first step (Jacobi after its initial propagation) ...
    assert all(gs[n][1] == ours[n][1] for n in PLANT)
    # ... then Jacobi feeds the controller's output of the previous sample (one step of
    # delay): a different discrete-time system. Measured over 0.5 s: 0.25 rad in phi, 1 cm in z.
    first = min(int(np.argmax(gs[n] != ours[n])) or len(gs) for n in PLANT)
    assert 1 < first < len(gs)
    # the README's "0.25 rad in phi and 1 cm in position" (measured 0.252 rad, 0.97 cm)
    assert 0.2 < float(np.max(np.abs(gs["plant.phi"] - ours["plant.phi"]))) < 0.3
    assert 0.005 < max(float(np.max(np.abs(gs[f"plant.{p}"] - ours[f"plant.{p}"]))) for p in "zxy") < 0.02
