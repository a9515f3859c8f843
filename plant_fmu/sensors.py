"""Measurement noise: what the vehicle's sensors report of its state (not in the paper, which
measures exactly).

Each of the 12 measured signals (eta, eta_dot, in the plant's state order) gets its own
zero-mean Gaussian noise with standard deviation sd_i, drawn once per communication point and
held over the step (a controller samples once per step):
- tc = 0: white, a new draw at every point;
- tc > 0: first-order Gauss-Markov with correlation time tc, n_k = a n_(k-1) + sqrt(1 - a^2) sd w_k,
  a = exp(-dt/tc) with dt the time since the last point; the first point is drawn from the
  stationary distribution (an estimator's output is band-limited).
The draws come from numpy's PCG64 seeded with `seed`; the generator's state and the last noise
are the sampler's state (state() / restore()), so an FMU state restores the same sequence.
"""
from __future__ import annotations

import math

import numpy as np

N_MEASURED = 12


class NoiseSampler:
    """The noise of one run: first() at the first communication point, next(dt) at each later one."""

    def __init__(self, sd, tc: float, seed: int) -> None:
        self.sd = np.array(sd, dtype=float)
        self.tc = float(tc)
        self._rng = np.random.Generator(np.random.PCG64(int(seed)))
        self.n = np.zeros(N_MEASURED)

    def first(self) -> np.ndarray:
        self.n = self._rng.standard_normal(N_MEASURED) * self.sd
        return self.n

    def next(self, dt: float) -> np.ndarray:
        w = self._rng.standard_normal(N_MEASURED) * self.sd
        if self.tc > 0.0:
            a = math.exp(-dt / self.tc)
            w = a * self.n + math.sqrt(1.0 - a * a) * w
        self.n = w
        return w

    def state(self) -> dict:
        """JSON-safe: the generator's state and the current noise."""
        return {"rng": self._rng.bit_generator.state, "n": [float(v) for v in self.n]}

    def restore(self, s: dict) -> None:
        """Back to a state() (ValueError when it is none)."""
        n = [float(v) for v in s["n"]]
        if len(n) != N_MEASURED:
            raise ValueError(f"measurement noise state has {len(n)} values; it needs {N_MEASURED}")
        bg = np.random.PCG64()
        bg.state = s["rng"]
        self._rng = np.random.Generator(bg)
        self.n = np.array(n)


def noise_parameters(angle: float, position: float, angle_rate: float, velocity: float, *,
                     tc: float = 0.0, seed: int = 0) -> dict:
    """Plant start values for the same sd on the three angles [rad], positions [m], angular rates
    [rad/s] and velocities [m/s]."""
    out = {f"sd_eta_{i}": float(angle if i <= 3 else position) for i in range(1, 7)}
    out.update({f"sd_eta_dot_{i}": float(angle_rate if i <= 3 else velocity) for i in range(1, 7)})
    return {**out, "noise_tc": float(tc), "noise_seed": int(seed)}
