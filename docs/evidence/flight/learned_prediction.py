"""The least error without foresight with a learned prediction (docs/FLIGHT.md, "The least error
without foresight"): `receding_error(predict="learned")` on the rotor-loss cases the profiles do
not meet, with the window and order of the fit varied. Writes learned_prediction.txt next to
this file; about 15 min on one core (each run's wall time is in the file).

    python docs/evidence/flight/learned_prediction.py
"""
from __future__ import annotations

from pathlib import Path

from orchestration.study import feasibility as F
from orchestration.study import profiles
from orchestration.study import receding as R

EVERY_07 = {f"rho_r_{j}": 0.7 for j in range(1, 5)}
ONE_06 = {"rho_r_1": 0.6, "rho_r_2": 1.0, "rho_r_3": 1.0, "rho_r_4": 1.0}
# (profile, case name, plant overrides, (window [s], order) of the fit)
RUNS = [("flight", "every rotor at 0.7", EVERY_07, (4.0, 16)), ("flight", "every rotor at 0.7", EVERY_07, (3.0, 12)),
        ("flight", "every rotor at 0.7", EVERY_07, (4.0, 8)), ("flight", "every rotor at 0.7", EVERY_07, (6.0, 20)),
        ("flight", "one rotor at 0.6", ONE_06, (4.0, 16)), ("x500", "every rotor at 0.7", EVERY_07, (4.0, 16))]


def main() -> None:
    lines = []
    for profile, name, over, (window, order) in RUNS:
        R.LEARN_WINDOW, R.LEARN_ORDER = window, order  # receding_error reads both at the call
        plant = F.plant_parameters({**profiles.scenario(profile).plant_parameters(), **over})
        r = R.receding_error(plant, t_stop=20.0, t_settle=12.0, horizon=2.0, predict="learned")
        lines.append(f"{profile}, {name}: {r.summary()} [{r.seconds:.0f} s]")
        print(lines[-1], flush=True)
    Path(__file__).with_name("learned_prediction.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
