"""Environments: the one protocol every trial runner talks to, and `make`, the one way to get one.

    env = make("sim:poppy")            # or "sim:desert", "hardware"
    out = env.rollout(q, rng)          # q (H, T, 4) joint targets, rad
    out.rewards (H,), out.valid (H,), out.info[h] (dict, with "reason" for an invalid trial)
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from learning.sim.morphology import JOINTS, Morphology, default_morphology


@dataclass
class Rollouts:
    rewards: np.ndarray  # (H,) forward displacement; cm in the simulator
    valid: np.ndarray  # (H,) bool: invalid trials carry a reason, never a reward of 0
    info: list[dict[str, Any]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rewards = np.asarray(self.rewards, dtype=float)
        self.valid = np.asarray(self.valid, dtype=bool)
        if self.rewards.shape != self.valid.shape or len(self.info) not in (0, len(self.rewards)):
            raise ValueError("Rollouts: rewards, valid and info need one entry per rollout")


class Env(Protocol):
    joint_names: tuple[str, ...]
    dt: float  # seconds per time step
    morphology: Morphology

    def rollout(self, q: np.ndarray, rng: np.random.Generator) -> Rollouts: ...


def _sim(medium_name: str) -> Callable[..., Env]:
    def build(morphology: Morphology, **overrides) -> Env:
        from learning.sim.env import SimEnv

        return SimEnv.create(medium_name, morphology, **overrides)
    return build


def _hardware(morphology: Morphology, **overrides) -> Env:
    try:
        from hardware.robot import HardwareEnv
    except ImportError as e:  # the [hardware] extra is not installed
        raise ValueError(f"env 'hardware' needs the hardware extra (pip install 'chelonia[hardware]'): {e}") from None
    return HardwareEnv.create(morphology, **overrides)


ENVIRONMENTS: dict[str, Callable[..., Env]] = {
    "sim:poppy": _sim("poppy"),
    "sim:desert": _sim("desert"),
    "hardware": _hardware,
}


def make(name: str, morphology: Morphology | None = None, **overrides) -> Env:
    """The environment `name` for a morphology (default: that of the default design)."""
    if name not in ENVIRONMENTS:
        raise ValueError(f"env {name!r}: must be one of {', '.join(ENVIRONMENTS)}")
    return ENVIRONMENTS[name](morphology or default_morphology(), **overrides)


def split_overrides(overrides: dict[str, Any], *targets: type) -> list[dict[str, Any]]:
    """Distribute keyword overrides over dataclasses by field name; ValueError for unknown keys."""
    out: list[dict[str, Any]] = [{} for _ in targets]
    for key, value in overrides.items():
        for i, t in enumerate(targets):
            if key in {f.name for f in dataclasses.fields(t)}:
                out[i][key] = value
                break
        else:
            known = sorted({f.name for t in targets for f in dataclasses.fields(t)} - {"name", "coef"})
            raise ValueError(f"unknown environment option {key!r}; known: {', '.join(known)}")
    return out


__all__ = ["Env", "Rollouts", "make", "ENVIRONMENTS", "JOINTS"]
