"""The x500_exact profile (controller_fmu/profiles/x500_exact.ssv; docs/FLIGHT.md, "The x500"):
x500.ssv with lower trigger thresholds, for exact measurements. What it changes against x500.ssv,
and the findings behind it (DESIGN_x500.md #12), through the two cores in-process at 5 ms."""
from __future__ import annotations

import numpy as np

from controller_fmu import profiles
from orchestration.study import profiles as P
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.results import PAPER_TABLE2
from plant_fmu.sensors import noise_parameters

TABLE2 = np.array(PAPER_TABLE2)  # the paper's event-triggered transmissions
NK_OFF = {f"noise_k_{i}": 0.0 for i in range(1, 7)}
CHANGED = {f"{n}_{i}" for n in ("s2", "band_share", "noise_k") for i in range(1, 7)}


def test_x500_exact_is_x500_with_lower_thresholds():
    exact, x500 = profiles.load("x500_exact"), profiles.load("x500")
    assert set(x500) <= set(exact)
    assert {k for k in exact if x500.get(k) != exact[k]} <= CHANGED
    for i in range(1, 7):
        assert exact[f"s2_{i}"] < x500[f"s2_{i}"], i
        assert exact[f"s1_{i}"] > exact[f"s2_{i}"] / (1 - 0.5), i  # eq. (15)'s s1 > s2/(1 - mu) up to mu 0.5
    sc, base = P.scenario("x500_exact"), P.scenario("x500")
    assert sc.plant == base.plant and sc.h == base.h == 0.005 and sc.profile == "x500_exact"


def test_x500_exact_errs_less_than_x500_within_table_2():
    """Without noise, one run each: no channel's error after 12 s grows by more than 5 % against
    x500.ssv's and roll, yaw and x fall by more than a tenth, with the transmissions under Table 2,
    at the price of more of them. Measured: roll 0.0042 against 0.0066 rad, yaw 0.0091 against
    0.0105 rad, z 0.0029 against 0.0030 m, x 0.0094 against 0.0112 m; 1536 against 1203
    transmissions (the 10-run spreads through the FMUs are in docs/FLIGHT.md)."""
    runs = {n: run_inprocess(P.scenario(n)) for n in ("x500", "x500_exact")}
    ratio = error_after(runs["x500_exact"]) / error_after(runs["x500"])
    assert np.all(ratio < 1.05) and np.all(ratio[[0, 2, 4]] < 0.9), ratio
    assert np.all(runs["x500_exact"]["n_tx"] <= TABLE2), runs["x500_exact"]["n_tx"]
    assert runs["x500_exact"]["n_tx"].sum() > runs["x500"]["n_tx"].sum()


def test_x500_exact_noise_aware_trigger_leaves_the_noiseless_run_alone():
    """Pitch's noise_k is 3, not x500.ssv's 4: with 4 its band lifted in this noiseless run."""
    a = run_inprocess(P.scenario("x500_exact"))
    b = run_inprocess(P.scenario("x500_exact", controller=NK_OFF))
    assert np.array_equal(a["n_tx"], b["n_tx"]) and np.array_equal(a["error"], b["error"])
    lifted = run_inprocess(P.scenario("x500_exact", controller={"noise_k_2": 4.0}))
    assert not np.array_equal(lifted["error"], a["error"])


def test_x500_exact_noise_findings():
    """docs/FLIGHT.md ("Measurement noise"): with white noise at L3 (seed 0) x500_exact stays under
    Table 2 with its errors within the targets; with noise correlated over 0.02 s at L2 (seed 0) it
    goes over Table 2 on more channels than x500.ssv (medians over 10 seeds: five against one)."""
    r = run_inprocess(P.scenario("x500_exact", plant=noise_parameters(1e-3, 1e-3, 5e-3, 5e-3)))
    assert np.all(r["n_tx"] <= TABLE2), r["n_tx"]
    assert error_after(r).max() < 0.05
    tc = noise_parameters(3e-4, 3e-4, 1e-3, 1e-3, tc=0.02)
    over = {n: int((run_inprocess(P.scenario(n, plant=tc))["n_tx"] > TABLE2).sum()) for n in ("x500", "x500_exact")}
    assert over["x500_exact"] > over["x500"], over
