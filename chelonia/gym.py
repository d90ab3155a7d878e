"""The simulator as Gymnasium environments, so that off-the-shelf optimisers and RL libraries can be put
beside GrouPS on the same crawler and medium.

    import gymnasium as gym
    import chelonia.gym                                    # registers the ids below
    env = gym.make("chelonia/Poppy-v0")                    # the default design on the lab's poppy seeds
    env = gym.make("chelonia/Desert-v0", design="5254b1")  # a tag in the home, a design folder or design.json

Ids: `chelonia/Poppy-v0` (sim:poppy) and `chelonia/Desert-v0` (sim:desert), one per simulated medium.

An episode is one gait trial, one step long. The simulator is quasi-static: a trial is a periodic
trajectory of joint targets that is marched through as a whole (learning.sim.crawler), and the reward is
the forward displacement it ends with, as in every learning run; stepping it control step by control
step would mean re-running the march from the start at every step. So:
- action: numbers in [-1, 1] (Gymnasium's advice for Box actions). By default (`action="policy"`) the
  periodic policy's coefficients theta (4 joints x J basis functions, flattened joint by joint), each in
  units of its joint's range (hi - lo): the parameters GrouPS, PoWER, CMA-ES and random search learn
  (learning.policy; T = 20, J = 10, the paper's basis unless `T`, `J` or `basis` say otherwise), around the
  neutral pose at 0. With `action="targets"`, the T x 4 joint targets themselves, step by step, -1 a joint's
  low limit and +1 its high one. Either way the targets are clipped and rate-limited as the robot's are
  (learning.protocol.command_path); `targets(action)` gives them in rad.
- observation: the design's neutral pose and joint limits (rad, 12 numbers: neutral, then low and high
  of each joint); constant for a design, the context an optimiser may condition on.
- reward: the forward displacement in cm; terminated after the one step.
- a trial without a quasi-static balance (learning.sim.env: not a measurement) gets `invalid_reward`
  (default 0.0, a number every library takes) with info["valid"] False and info["reason"] saying why;
  chelonia's own learners drop such trials, and an optimiser can too by reading info["valid"].
- info: valid, reason, and the trial's numbers as the ledger records them (distance_cm, energy_j,
  stall_share, lateral_cm, yaw_deg, ...; the trajectories left out).
- the medium's ground (heterogeneous in the desert) is drawn from the env's seeded generator: the same
  reset seed and action give the same reward.

Other keyword arguments of gym.make: `home` (where a design tag is looked up; default $CHELONIA_HOME or
./outputs) and `sim` (a dict of simulator options, e.g. {"body": "rigid6"} or {"day": "day2"}).
Needs gymnasium (`pip install 'chelonia[gym]'`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError:  # the gym extra is optional
    raise ImportError("chelonia.gym needs gymnasium: pip install 'chelonia[gym]'") from None

from chelonia.errors import UserError
from chelonia.jobs.envs import make
from chelonia.model.morphology import morphology_of
from chelonia.model.spec import CrawlerDesign
from learning.algos import policy_options
from learning.envs import SIMULATED
from learning.policy import PeriodicPolicy

IDS = {f"chelonia/{medium.capitalize()}-v0": env for env, medium in SIMULATED.items()}
ACTIONS = ("policy", "targets")
# the trial's numbers an info carries (lists, the trajectories, left out)
INFO_KEYS = (
    "distance_cm",
    "lateral_cm",
    "yaw_deg",
    "energy_j",
    "stall_share",
    "overload_share",
    "hold_share",
    "max_sinkage_cm",
    "max_lift_cm",
    "max_fin_bend_mm",
    "worst_balance",
    "converged",
)


def load(design: CrawlerDesign | str | Path | None, home: str | Path | None = None) -> CrawlerDesign:
    """The design: None (the default design), a CrawlerDesign, a design folder or its design.json, a TOML
    design file, or a tag (or unique prefix) registered in `home`."""
    if design is None:
        return CrawlerDesign()
    if isinstance(design, CrawlerDesign):
        return design
    path = Path(design)
    if path.is_dir():
        path = path / "design.json"
    if path.suffix == ".json" and path.is_file():
        return CrawlerDesign.from_json(json.loads(path.read_text()))
    if path.suffix == ".toml":
        return CrawlerDesign.from_toml(path)
    from chelonia.jobs.designs import load_design
    from chelonia.store.home import readable_home
    from chelonia.store.ledger import Ledger

    root = readable_home(home)
    if not (root / "chelonia.sqlite").exists():
        raise UserError(f"design {design!r}: no such file, and no ledger in {root} to look the tag up in")
    with Ledger(root, read_only=True) as led:  # only read: an older ledger is read as it is
        return load_design(led, str(design))


class CrawlerEnv(gymnasium.Env):
    """One gait trial of a design in a simulated medium per episode (the module's docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        env: str = "sim:poppy",
        design: CrawlerDesign | str | Path | None = None,
        home: str | Path | None = None,
        action: str = "policy",
        T: int | None = None,
        J: int | None = None,
        basis: str | None = None,
        invalid_reward: float = 0.0,
        sim: dict[str, Any] | None = None,
    ):
        if env not in SIMULATED:
            raise ValueError(f"env {env!r}: must be one of {', '.join(SIMULATED)}")
        if action not in ACTIONS:
            raise ValueError(f"action {action!r}: must be one of {', '.join(ACTIONS)}")
        if not np.isfinite(invalid_reward):
            raise ValueError(f"invalid_reward = {invalid_reward!r}: must be a finite number")
        self.design = load(design, home)
        self.morphology = morphology_of(self.design)
        self.sim = make(env, self.morphology, **(sim or {}))
        given = {k: v for k, v in {"T": T, "J": J, "basis": basis}.items() if v is not None}
        m = self.morphology
        self.policy = PeriodicPolicy(
            **policy_options(given), neutral=tuple(m.neutral_rad), limits=tuple(map(tuple, m.limits_rad))
        )
        self.mode = action
        self.invalid_reward = float(invalid_reward)
        limits = np.asarray(m.limits_rad, dtype=float)
        neutral = np.asarray(m.neutral_rad, dtype=float)
        self._obs = np.concatenate([neutral, limits[:, 0], limits[:, 1]]).astype(np.float32)
        self.observation_space = spaces.Box(low=-np.pi, high=np.pi, shape=(12,), dtype=np.float32)  # angles, rad
        P = self.policy
        self.limits = limits
        size = P.D * P.J if action == "policy" else P.T * P.D
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(size,), dtype=np.float64)
        self.env_name = env

    def targets(self, action: np.ndarray) -> np.ndarray:
        """The joint targets (T, 4) rad an action stands for."""
        a = np.asarray(action, dtype=float).reshape(-1)
        if a.shape != self.action_space.shape:
            raise ValueError(f"action: shape {np.shape(action)}, expected {self.action_space.shape}")
        a = np.clip(a, -1.0, 1.0)
        P, lo, hi = self.policy, self.limits[:, 0], self.limits[:, 1]
        if self.mode == "policy":
            theta = a.reshape(P.D, P.J) * (hi - lo)[:, None]
            return P.trajectories(theta[None])[0]
        return lo + (a.reshape(P.T, P.D) + 1.0) / 2.0 * (hi - lo)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        return self._obs.copy(), {"design": self.design.tag, "env": self.env_name}

    def step(self, action):
        q = self.targets(action)
        out = self.sim.rollout(q[None], self.np_random)
        valid = bool(out.valid[0])
        trial = out.info[0] if out.info else {}
        info: dict[str, Any] = {"valid": valid, "reason": trial.get("reason")}
        info.update({k: trial[k] for k in INFO_KEYS if k in trial})
        reward = float(out.rewards[0]) if valid else self.invalid_reward
        return self._obs.copy(), reward, True, False, info


def register() -> list[str]:
    """Register the ids (once; importing chelonia.gym does it) and return them."""
    for env_id, env in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="chelonia.gym:CrawlerEnv", kwargs={"env": env})
    return list(IDS)


register()
