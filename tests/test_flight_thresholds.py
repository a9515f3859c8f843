"""flight.ssv's trigger (DESIGN.md #44, #45; docs/FLIGHT.md, "Against the targets of issue 8"): the
split attitude reference (phi_d, theta_d from beta, tau_T from the held u_a) with narrower roll and
pitch bands, lower absolute thresholds, a first-order hold at half slope on z, x, y that pays for
them, and u_switch 0.2 N. The findings behind each, through the two cores in-process, one run
each (the 10- and 20-run spreads through the FMUs are in docs/FLIGHT.md)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from orchestration.study import profiles as P
from orchestration.study.inprocess import error_after, run_inprocess
from orchestration.study.results import PAPER_TABLE2

TABLE2 = np.array(PAPER_TABLE2)  # the paper's event-triggered transmissions
ZERO_ORDER_HOLD = {f"hold_slope_{i}": 0.0 for i in (4, 5, 6)}
# flight.ssv #44's attitude reference and roll/pitch trigger (before the split)
PROFILE_44 = {"attitude_reference": "transmitted", "s2_1": 0.18, "s2_2": 0.05, "band_share_1": 1.0,
              "band_share_2": 1.0}


@lru_cache(maxsize=None)
def _flight(h: float = 0.005, **controller) -> dict:
    """One in-process run of the flight scenario (the tests below share the shipped profile's)."""
    return run_inprocess(P.scenario("flight", h=h, controller=controller))


@pytest.mark.parametrize("h", [0.001, 0.005])
def test_flight_event_within_20_percent_of_time_triggered(h):
    """Issue 8's target: every channel's event-triggered error after 12 s within 20 % of the
    time-triggered run's, under Table 2. Measured, 1 ms: ratios 1.09, 1.12, 1.07, 1.03, 0.92,
    1.00 with 621, 798, 188, 201, 212, 249 transmissions (#44: pitch 1.32); 5 ms: 0.88, 0.99,
    1.11, 1.02, 0.98, 1.00 with 442, 555, 174, 177, 195, 225 (profile 43: yaw 1.37)."""
    event = _flight(h)
    time = _flight(h, trigger="time")
    ratio = error_after(event) / error_after(time)
    assert np.all(ratio <= 1.2), ratio
    assert np.all(event["n_tx"] <= TABLE2), event["n_tx"]


def test_flight_split_reference_pays_for_the_narrower_roll_pitch_band():
    """With the attitude references from the held u_a ("transmitted") and the same thresholds, each
    x or y transmission steps phi_d or theta_d, and roll and pitch go over Table 2 at 1 ms
    (measured 1437, 2921 against 712, 1636); the split sends 621, 798."""
    split = _flight(0.001)
    held = _flight(0.001, attitude_reference="transmitted")
    assert np.all(split["n_tx"][:2] <= TABLE2[:2]), split["n_tx"]
    assert np.all(held["n_tx"][:2] > TABLE2[:2]), held["n_tx"]


def test_flight_hold_pays_for_the_lower_thresholds():
    """With the zero-order hold on z, x, y and the same thresholds, z, x and y go over Table 2
    (measured 281, 414, 409 against 271, 246, 260); the hold sends 177, 195, 225."""
    held = _flight()
    zoh = _flight(**ZERO_ORDER_HOLD)
    assert np.all(held["n_tx"][3:] <= TABLE2[3:]), held["n_tx"]
    assert np.all(zoh["n_tx"][3:] > TABLE2[3:]), zoh["n_tx"]


def test_flight_u_switch_keeps_mu_half_at_10_ms():
    """flight_trigger's hardest case off the paper's step: mu 0.5 on every channel at 10 ms. With
    u_switch 0.2 N every error after 12 s is under 0.05 (measured: position 0.029 m). Why 0.2 and
    not profile 43's 0.3: with #44's reference and thresholds and 0.3, z was 0.085 m at t = 12 s
    (DESIGN.md, eleventh round; with #45's split 0.3 converges too, 0.027 m)."""
    mu = {f"mu_{i}": 0.5 for i in range(1, 7)}
    capped = run_inprocess(P.scenario("flight", h=0.01, controller=mu))
    wider = run_inprocess(P.scenario("flight", h=0.01, controller={**mu, **PROFILE_44,
                                                                   **{f"u_switch_{i}": 0.3 for i in (4, 5, 6)}}))
    assert error_after(capped).max() < 0.05, error_after(capped)
    assert error_after(wider)[3] > 0.05, error_after(wider)
