"""The simulator's environments and `make`, the one way to get one (the application shell's registry,
`chelonia.jobs.envs`, adds the robot).

    env = make("sim:poppy")            # or "sim:desert"
    out = env.rollout(q, rng)          # q (H, T, 4) joint targets, rad
"""
from __future__ import annotations

from learning.protocol import Env, Rollouts, check_env, split_overrides
from learning.sim.env import SimEnv
from learning.protocol import JOINTS
from learning.sim.morphology import Morphology, default_morphology

SIMULATED = {"sim:poppy": "poppy", "sim:desert": "desert"}


def make(name: str, morphology: Morphology | None = None, **overrides) -> Env:
    """The simulated environment `name` for a morphology (default: that of the default design)."""
    if name not in SIMULATED:
        raise ValueError(f"env {name!r}: must be one of {', '.join(SIMULATED)}")
    return SimEnv.create(SIMULATED[name], morphology or default_morphology(), **overrides)


__all__ = ["Env", "Rollouts", "check_env", "make", "split_overrides", "SIMULATED", "JOINTS"]
