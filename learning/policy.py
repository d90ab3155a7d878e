"""Periodic policies: joint targets as weighted sums of periodic basis functions.

The paper's basis (Luck et al., RSS 2017): T = 20 steps, J = 10 functions,
    phi_j(t) = sin(720° t / T + 360° (j - 1) / J),   a_i(t) = sum_j theta_ij phi_j(t),
    q_i(t) = clip(neutral_i + a_i(t), limits_i).
For J >= 2 these phase-shifted sines span only {sin wt, cos wt}: per joint only an amplitude and
a phase reach the robot. `basis="harmonics"` (sin/cos of harmonics 1..J/2 of the same base
frequency) and `basis="harmonics+offset"` (plus a constant) are richer options.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BASES = ("paper", "harmonics", "harmonics+offset")


def basis_matrix(T: int, J: int, kind: str = "paper") -> np.ndarray:
    """Phi: (J, T), row j is basis function j sampled at t = 0..T-1."""
    t = np.arange(T, dtype=float)
    w = 4.0 * np.pi / T  # 720° over T steps: two cycles per trajectory
    if kind == "paper":
        j = np.arange(J, dtype=float)[:, None]
        return np.sin(w * t[None, :] + 2.0 * np.pi * j / J)
    if kind in ("harmonics", "harmonics+offset"):
        rows = [np.ones(T)] if kind == "harmonics+offset" else []
        k = 1
        while len(rows) < J:
            rows.append(np.sin(k * w * t))
            if len(rows) < J:
                rows.append(np.cos(k * w * t))
            k += 1
        return np.array(rows)
    raise ValueError(f"basis {kind!r}: must be one of {', '.join(BASES)}")


@dataclass(frozen=True)
class PeriodicPolicy:
    """theta (H, D, J) -> joint targets q (H, T, D) in radians."""

    T: int = 20
    J: int = 10
    basis: str = "paper"
    neutral: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)  # rad
    limits: tuple[tuple[float, float], ...] = ((-np.pi, np.pi),) * 4  # rad
    phi: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.T < 2 or self.J < 1:
            raise ValueError(f"PeriodicPolicy: T = {self.T}, J = {self.J}: need T >= 2 and J >= 1")
        if len(self.limits) != len(self.neutral):
            raise ValueError("PeriodicPolicy: neutral and limits need one entry per joint")
        object.__setattr__(self, "phi", basis_matrix(self.T, self.J, self.basis))

    @property
    def D(self) -> int:
        return len(self.neutral)

    def actions(self, theta: np.ndarray) -> np.ndarray:
        """a (H, T, D) = theta @ Phi, before the neutral offset and clipping."""
        theta = np.asarray(theta, dtype=float)
        if theta.ndim == 2:
            theta = theta[None]
        if theta.shape[1:] != (self.D, self.J):
            raise ValueError(f"theta: shape {theta.shape}, expected (H, {self.D}, {self.J})")
        return np.einsum("hdj,jt->htd", theta, self.phi)

    def trajectories(self, theta: np.ndarray) -> np.ndarray:
        """q (H, T, D) rad: neutral + theta @ Phi, clipped to the joint limits."""
        q = self.actions(theta) + np.asarray(self.neutral)[None, None, :]
        lim = np.asarray(self.limits, dtype=float)
        return np.clip(q, lim[:, 0], lim[:, 1])
