"""flight.ssv's trigger (DESIGN.md #44; docs/FLIGHT.md, "Against the targets of issue 8"): lower
absolute thresholds, a first-order hold at half slope on z, x, y that pays for them, and u_switch
0.2 N. The findings behind each, through the two cores in-process, one run each (the 10- and
20-run spreads through the FMUs are in docs/FLIGHT.md)."""
from __future__ import annotations

import numpy as np

from orchestration.study import profiles as P
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.results import PAPER_TABLE2

TABLE2 = np.array(PAPER_TABLE2)  # the paper's event-triggered transmissions
ZERO_ORDER_HOLD = {f"hold_slope_{i}": 0.0 for i in (4, 5, 6)}


def test_flight_event_within_20_percent_of_time_triggered_at_5_ms():
    """Issue 8's target at the paper's step: every channel's event-triggered error after 12 s
    within 20 % of the time-triggered run's, under Table 2. Measured: ratios 0.93, 1.15, 1.16,
    1.07, 0.96, 1.08 with 457, 1048, 176, 172, 195, 236 transmissions (profile 43: yaw 1.37)."""
    event = run_inprocess(P.scenario("flight"))
    time = run_inprocess(P.scenario("flight", controller={"trigger": "time"}))
    ratio = error_after(event) / error_after(time)
    assert np.all(ratio <= 1.2), ratio
    assert np.all(event["n_tx"] <= TABLE2), event["n_tx"]


def test_flight_hold_pays_for_the_lower_thresholds():
    """With the zero-order hold on z, x, y and the same thresholds, z, x and y go over Table 2
    (measured 279, 417, 413 against 271, 246, 260); the hold sends 172, 195, 236."""
    held = run_inprocess(P.scenario("flight"))
    zoh = run_inprocess(P.scenario("flight", controller=ZERO_ORDER_HOLD))
    assert np.all(held["n_tx"][3:] <= TABLE2[3:]), held["n_tx"]
    assert np.all(zoh["n_tx"][3:] > TABLE2[3:]), zoh["n_tx"]


def test_flight_u_switch_keeps_mu_half_at_10_ms():
    """flight_trigger's hardest case off the paper's step: mu 0.5 on every channel at 10 ms. With
    u_switch 0.2 N every error after 12 s is under 0.05 (measured: position 0.039 m); with the
    0.3 N of profile 43 and #44's hold, z is 0.085 m at t = 12 s (DESIGN.md, eleventh round)."""
    mu = {f"mu_{i}": 0.5 for i in range(1, 7)}
    capped = run_inprocess(P.scenario("flight", h=0.01, controller=mu))
    wider = run_inprocess(P.scenario("flight", h=0.01, controller={**mu, **{f"u_switch_{i}": 0.3 for i in (4, 5, 6)}}))
    assert error_after(capped).max() < 0.05, error_after(capped)
    assert error_after(wider)[3] > 0.05, error_after(wider)
