"""The simulator as an environment: `sim:poppy` (the lab bed) and `sim:desert`.

Each rollout's info carries what the robot would have logged: the commanded and the reached joint
angles at every control step, the joints' torques, the servos' electrical energy, the fins' largest
bending, and whether every sub-step's force balance was solved. A rollout whose balance could not be
met even approximately (a quasi-static state need not exist where the fins lift the body) is invalid
with that reason: it is not a measurement.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from learning.protocol import Rollouts, split_overrides
from learning.sim.crawler import SIM_VERSION, Crawler, SimConfig, SimResult, model_version
from learning.sim.media import DESERT_DAYS, Medium, medium
from learning.sim.morphology import JOINTS, Morphology

BALANCE_TOL = 0.02  # a sub-step off balance by more than 2 % of the weight (or of a stall torque) is a failure
CONTINUOUS_SHARE = 0.2  # of stall torque: the most for stable continuous motion (ROBOTIS XL-320 e-manual, "Specifications")


def bad_time(res: SimResult, h: int) -> float:
    """The time (s) at the end of rollout h's worst-balanced sub-step."""
    return float(np.cumsum(res.durations)[int(np.argmax(res.residual[h]))])


@dataclass(frozen=True)
class SimOptions:
    day: str = ""  # desert field day ("day1", "day2"): sets the water content measured that day


@dataclass
class SimEnv:
    medium: Medium
    morphology: Morphology
    config: SimConfig = field(default_factory=SimConfig)
    joint_names: tuple[str, ...] = JOINTS
    deterministic: bool = True  # the same q and rng give the same rollouts
    last: SimResult | None = None
    version: str = SIM_VERSION

    @classmethod
    def create(cls, medium_name: str, morphology: Morphology, **overrides) -> "SimEnv":
        med_o, cfg_o, env_o = split_overrides(overrides, Medium, SimConfig, SimOptions)
        opts = SimOptions(**env_o)
        if opts.day:
            if opts.day not in DESERT_DAYS:
                raise ValueError(f"day = {opts.day!r}: must be one of {', '.join(DESERT_DAYS)}")
            med_o.setdefault("moisture_pct", DESERT_DAYS[opts.day])
        if "fin_grid" in cfg_o:
            cfg_o["fin_grid"] = tuple(cfg_o["fin_grid"])
        return cls(medium(medium_name, **med_o), morphology, SimConfig(**cfg_o))

    def __post_init__(self) -> None:
        if self.config.servo and self.morphology.servo is None:
            self.config = dataclasses.replace(self.config, servo=False)
        self.crawler = Crawler(self.morphology, self.medium, self.config)
        self.version = model_version(self.config.body, self.config.mount)

    @property
    def dt(self) -> float:
        return self.morphology.step_s

    @property
    def name(self) -> str:
        return f"sim:{self.medium.name}"

    def rollout(self, q: np.ndarray, rng: np.random.Generator) -> Rollouts:
        """Simulate H trajectories; the rng draws the ground of heterogeneous media."""
        res = self.crawler.simulate(q, rng)
        self.last = res
        stall = self.morphology.servo.stall_torque if self.crawler.servo is not None else None
        commanded, reached = res.commanded, res.at_steps(res.joints)
        torque = res.torque.reshape(len(res.reward), -1, res.substeps, 4).mean(axis=2)  # per control step
        worst = res.residual.max(axis=1)
        valid = np.isfinite(res.reward) & (worst <= BALANCE_TOL)
        hold = res.hold_share()
        pose = res.pose
        if stall is not None:  # the share of time some joint works above the continuous-duty torque
            over = (np.abs(res.torque) > CONTINUOUS_SHARE * stall).any(axis=2)
            overload = (over * res.durations[None, :]).sum(axis=1) / res.durations.sum()
        info = []
        for h in range(len(res.reward)):
            d = {
                "distance_cm": float(res.reward[h]),
                "lateral_cm": float(res.path[h, -1, 1]),
                "yaw_deg": float(np.degrees(res.path[h, -1, 2])),
                "max_sinkage_cm": float(max(0.0, -res.sinkage[h].min())),
                "max_lift_cm": float(max(0.0, res.sinkage[h].max())),
                "roll_range_deg": [float(v) for v in np.degrees([pose[h, :, 3].min(), pose[h, :, 3].max()])],
                "pitch_range_deg": [float(v) for v in np.degrees([pose[h, :, 4].min(), pose[h, :, 4].max()])],
                "hold_share": None if np.isnan(hold[h]) else float(hold[h]),
                "converged": bool(res.converged[h]),
                "worst_balance": float(worst[h]),
                "energy_j": float(res.energy[h]),
                "peak_torque_nm": [float(v) for v in np.abs(res.torque[h]).max(axis=0)],
                "max_fin_bend_mm": float(10.0 * np.abs(res.deflection[h]).max()),
                "commanded_rad": np.round(commanded[h], 5).tolist(),
                "reached_rad": np.round(reached[h], 5).tolist(),
                "torque_nm": np.round(torque[h], 5).tolist(),
                "sim_version": self.version,
            }
            if stall is not None:
                d["stall_share"] = float(np.abs(res.torque[h]).max() / stall)
                d["overload_share"] = float(overload[h])
            if not valid[h]:
                d["reason"] = (f"simulator: no quasi-static balance in a sub-step (off by {worst[h]:.3g} of the "
                               f"weight or stall torque) at t = {bad_time(res, h):.2f} s")
            info.append(d)
        return Rollouts(res.reward.copy(), valid, info)
