"""Measurement noise for the in-process closed loop: what a controller sees of a real vehicle.

The controller gets eta + n_eta and eta_dot + n_rate at every communication point; the plant
and the reported errors stay true. Each of the 12 measured signals gets its own noise sequence,
zero-mean Gaussian with standard deviation sd_i, held over the step (the controller samples once
per step):
- tc = 0: white, a new draw at every sample;
- tc > 0: first-order Gauss-Markov with correlation time tc, n_k = a n_(k-1) + sqrt(1 - a^2) sd w_k,
  a = exp(-h/tc), started in its stationary distribution (an estimator's output is band-limited).

Not in the paper, which assumes exact measurements; it is a study of the flight profiles
(docs/FLIGHT.md, "Measurement noise").
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

N_MEASURED = 12  # phi, theta, psi, z, x, y and their rates, in the controller's input order
UNITS = ("rad",) * 3 + ("m",) * 3 + ("rad/s",) * 3 + ("m/s",) * 3
NAMES = ("phi", "theta", "psi", "z", "x", "y") + tuple(f"{c}_dot" for c in ("phi", "theta", "psi", "z", "x", "y"))


@dataclass(frozen=True)
class MeasurementNoise:
    """sd: 12 standard deviations (eta: rad, rad, rad, m, m, m; then eta_dot: rad/s, m/s);
    tc: s, correlation time (0: white); seed: of numpy's default generator."""

    sd: tuple[float, ...] = field(default=(0.0,) * N_MEASURED)
    tc: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        sd = tuple(self.sd)
        if len(sd) != N_MEASURED:
            raise ValueError(f"noise sd has {len(sd)} entries; it needs {N_MEASURED} ({', '.join(NAMES)})")
        for name, unit, v in zip(NAMES, UNITS, sd):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"noise sd of {name} = {v!r} {unit} is outside the valid range [0, inf)")
        object.__setattr__(self, "sd", tuple(float(v) for v in sd))
        if not (math.isfinite(self.tc) and self.tc >= 0):
            raise ValueError(f"noise tc = {self.tc!r} s is outside the valid range [0, inf) (0: white)")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"noise seed = {self.seed!r} is not an integer in [0, inf)")

    @classmethod
    def levels(cls, angle: float, position: float, angle_rate: float, velocity: float, *, tc: float = 0.0,
               seed: int = 0) -> "MeasurementNoise":
        """The same sd on the three angles [rad], positions [m], angular rates [rad/s], velocities [m/s]."""
        return cls((angle,) * 3 + (position,) * 3 + (angle_rate,) * 3 + (velocity,) * 3, tc, seed)

    @property
    def off(self) -> bool:
        return not any(self.sd)

    def sampler(self, h: float) -> "NoiseSampler":
        return NoiseSampler(self, h)


class NoiseSampler:
    """The noise of one run, sample by sample (next() gives the 12 values at the next sample)."""

    def __init__(self, noise: MeasurementNoise, h: float) -> None:
        self._sd = np.array(noise.sd)
        self._rng = np.random.default_rng(noise.seed)
        self._a = math.exp(-h / noise.tc) if noise.tc > 0 else 0.0
        self._b = math.sqrt(1.0 - self._a * self._a)
        self._n: Optional[np.ndarray] = None

    def next(self) -> np.ndarray:
        w = self._rng.standard_normal(N_MEASURED) * self._sd
        self._n = w if self._n is None else self._a * self._n + self._b * w
        return self._n

