"""Tie the simulator to a lab's robot: fit medium parameters to measured (trajectory, distance) pairs."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize

from learning.sim.crawler import Crawler, SimConfig
from learning.sim.media import Medium
from learning.sim.morphology import Morphology

PARAMS = ("zeta", "belly_mu", "eps_rel")  # what `calibrate` fits by default


@dataclass(frozen=True)
class Calibration:
    medium: Medium  # the medium with the fitted parameters
    params: dict[str, float]
    rms_cm: float  # residual root-mean-square distance error
    evaluations: int


def calibrate(morphology: Morphology, start: Medium, q: np.ndarray, distance_cm: np.ndarray,
              params: tuple[str, ...] = PARAMS, config: SimConfig | None = None,
              rng: np.random.Generator | None = None) -> Calibration:
    """Least squares over log-parameters: min sum (sim(q_i) - distance_i)^2.

    q (N, T, 4) trajectories that were run on the robot, distance_cm (N,) what the camera measured.
    Heterogeneous media are fitted on the same ground draw every evaluation (a fixed rng seed)."""
    q = np.asarray(q, dtype=float)
    d = np.asarray(distance_cm, dtype=float)
    if q.ndim != 3 or len(q) != len(d) or len(d) < len(params):
        raise ValueError(f"calibrate: need N >= {len(params)} trajectories (N, T, 4) and N distances, "
                         f"got q {q.shape} and {d.shape}")
    seed = int((rng or np.random.default_rng(0)).integers(2**31))
    x0 = np.log([getattr(start, p) for p in params])
    count = [0]

    def simulate(x):
        count[0] += 1
        med = start.with_(**dict(zip(params, np.exp(x))))
        return Crawler(morphology, med, config or SimConfig()).simulate(q, np.random.default_rng(seed)).reward

    fit = optimize.least_squares(lambda x: simulate(x) - d, x0, diff_step=1e-3, x_scale=1.0, xtol=1e-8,
                                 ftol=1e-10, max_nfev=200)
    values = dict(zip(params, np.exp(fit.x)))
    return Calibration(start.with_(**values), {k: float(v) for k, v in values.items()},
                       float(np.sqrt(np.mean(fit.fun**2))), count[0])
