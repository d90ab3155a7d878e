"""The simulator as an environment: `sim:poppy` (the lab bed) and `sim:desert`."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from learning.envs import Rollouts, split_overrides
from learning.sim.crawler import Crawler, SimConfig, SimResult
from learning.sim.media import DESERT_DAYS, Medium, medium
from learning.sim.morphology import JOINTS, Morphology


@dataclass(frozen=True)
class SimOptions:
    dt: float = 0.1  # seconds per time step (the servos' step time on the robot)
    day: str = ""  # desert field day ("day1", "day2"): sets the moisture factor


@dataclass
class SimEnv:
    medium: Medium
    morphology: Morphology
    config: SimConfig = field(default_factory=SimConfig)
    dt: float = 0.1
    joint_names: tuple[str, ...] = JOINTS
    deterministic: bool = True  # the same q and rng give the same rollouts
    last: SimResult | None = None

    @classmethod
    def create(cls, medium_name: str, morphology: Morphology, **overrides) -> "SimEnv":
        med_o, cfg_o, env_o = split_overrides(overrides, Medium, SimConfig, SimOptions)
        opts = SimOptions(**env_o)
        if opts.day:
            if opts.day not in DESERT_DAYS:
                raise ValueError(f"day {opts.day!r}: must be one of {', '.join(DESERT_DAYS)}")
            med_o.setdefault("day_factor", DESERT_DAYS[opts.day])
        if "fin_grid" in cfg_o:
            cfg_o["fin_grid"] = tuple(cfg_o["fin_grid"])
        return cls(medium(medium_name, **med_o), morphology, SimConfig(**cfg_o), dt=opts.dt)

    def __post_init__(self) -> None:
        self.crawler = Crawler(self.morphology, self.medium, self.config)

    @property
    def name(self) -> str:
        return f"sim:{self.medium.name}"

    def rollout(self, q: np.ndarray, rng: np.random.Generator) -> Rollouts:
        """Simulate H trajectories; the rng draws the ground of heterogeneous media."""
        res = self.crawler.simulate(q, rng)
        self.last = res
        info = []
        for h in range(len(res.reward)):
            info.append({
                "distance_cm": float(res.reward[h]),
                "lateral_cm": float(res.path[h, -1, 1]),
                "yaw_deg": float(np.degrees(res.path[h, -1, 2])),
                "max_sinkage_cm": float(max(0.0, -res.sinkage[h].min())),
                "converged": bool(res.converged[h]),
            })
        return Rollouts(res.reward.copy(), np.isfinite(res.reward), info)
