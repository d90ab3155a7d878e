"""Every environment a run can use, by name: the simulator's and the robot. The application shell keeps
this registry because it is the part that knows both."""

from __future__ import annotations

from typing import Callable

from learning import envs as sim_envs
from learning.protocol import Env
from learning.sim.morphology import Morphology, default_morphology


def _hardware(morphology: Morphology, **overrides) -> Env:
    try:  # the [hardware] extra is optional: its modules load only for the robot
        from hardware.robot import HardwareEnv
    except ImportError as e:
        raise ValueError(f"env 'hardware' needs the hardware extra (pip install 'chelonia[hardware]'): {e}") from None
    return HardwareEnv.create(morphology, **overrides)


ENVIRONMENTS: dict[str, Callable[..., Env]] = {
    **{name: (lambda m, _n=name, **o: sim_envs.make(_n, m, **o)) for name in sim_envs.SIMULATED},
    "hardware": _hardware,
}


def make(name: str, morphology: Morphology | None = None, **overrides) -> Env:
    """The environment `name` for a morphology (default: that of the default design)."""
    if name not in ENVIRONMENTS:
        raise ValueError(f"env {name!r}: must be one of {', '.join(ENVIRONMENTS)}")
    return ENVIRONMENTS[name](morphology or default_morphology(), **overrides)
