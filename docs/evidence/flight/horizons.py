"""The least error without foresight over other horizons (docs/FLIGHT.md, "The least error
without foresight"): `receding_error` on paper_x's two rotor-loss cases the flight profile does
not meet, holding the present over 0.25 to 3 s (2 s is in the feasibility.txt files, 4 s in
FLIGHT.md), and the learned prediction over a 4 s horizon. Writes horizons.txt next to this file;
about 20 min on one core (each run's wall time is in the file).

    python docs/evidence/flight/horizons.py
"""
from __future__ import annotations

from pathlib import Path

from orchestration.study import feasibility as F
from orchestration.study import profiles
from orchestration.study import receding as R

from learned_prediction import EVERY_07, ONE_06  # this folder is on sys.path when run as a script

# (case name, plant overrides, prediction, horizon [s], (window [s], order) of a learned fit)
RUNS = ([(name, over, "present", h, None) for name, over in (("every rotor at 0.7", EVERY_07), ("one rotor at 0.6", ONE_06))
         for h in (0.25, 0.5, 1.0, 1.5, 3.0)]
        + [("one rotor at 0.6", ONE_06, "learned", 4.0, fit) for fit in ((4.0, 16), (6.0, 20))])


def main() -> None:
    lines = []
    for name, over, predict, horizon, fit in RUNS:
        if fit:
            R.LEARN_WINDOW, R.LEARN_ORDER = fit  # receding_error reads both at the call
        plant = F.plant_parameters({**profiles.scenario("flight").plant_parameters(), **over})
        r = R.receding_error(plant, t_stop=20.0, t_settle=12.0, horizon=horizon, predict=predict)
        lines.append(f"flight, {name}: {r.summary()} [{r.seconds:.0f} s]")
        print(lines[-1], flush=True)
    Path(__file__).with_name("horizons.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
