"""The environment protocol every trial runner talks to: joint targets in, rewards out.

    out = env.rollout(q, rng)          # q (H, T, 4) joint targets, rad, joint order JOINTS
    out.rewards (H,), out.valid (H,), out.info[h] (dict, with "reason" for an invalid trial)

`Env` names every attribute a caller uses; the capabilities only some environments have (trials reported one by
one, a log folder, a result to read back, a connection to close) are read through the functions below, which
give each its default, so that no caller guesses. `check_env` (after Gymnasium's `check_env`) holds an
environment to the protocol.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import inspect
from pathlib import Path
from typing import Any, Callable, Protocol

import numpy as np

JOINTS = ("fin_left", "fin_right", "base_left", "base_right")  # the joint order everywhere (tests/test_kinematics.py)
TrialReport = Callable[[int, "float | None", bool, dict], None]  # on_trial(h, reward or None, valid, info)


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
    """What every environment has (the simulator's learning.sim.env.SimEnv, the robot's hardware.robot.HardwareEnv).

    Capabilities some have, each read through its function here with its default:
    - `trial_by_trial: bool` (default False): rollout() runs the trials one at a time and takes
      `on_trial=` (TrialReport), calling it as each trial ends, so each is recorded before the next (the robot);
    - `set_log_dir(path)`: where the environment logs its trials (the robot's trial log and frames);
    - `last`: the full result of the last rollout (the simulator's SimResult: body paths, joint angles);
    - `close()`: release what the environment holds (the robot's port, camera, reset).
    """

    @property
    def joint_names(self) -> tuple[str, ...]: ...  # JOINTS

    @property
    def dt(self) -> float: ...  # seconds per time step

    @property
    def morphology(self) -> Any: ...  # learning.sim.morphology.Morphology: neutral angles, limits (rad), ...

    @property
    def deterministic(self) -> bool: ...  # the same q and rng give the same rollouts: a resumed run re-runs them

    def rollout(self, q: np.ndarray, rng: np.random.Generator) -> Rollouts: ...


class TrialByTrialEnv(Env, Protocol):
    """An Env whose rollout reports each trial as it ends (`trial_by_trial = True`; the robot)."""

    def rollout(self, q: np.ndarray, rng: np.random.Generator,  # type: ignore[override]
                on_trial: TrialReport | None = None) -> Rollouts: ...


def trial_by_trial(env: Env) -> bool:
    """Whether env.rollout takes on_trial= and reports each trial as it ends (default False)."""
    return bool(getattr(env, "trial_by_trial", False))


def deterministic(env: Env) -> bool:
    """Whether env gives the same rollouts for the same q and rng (default False: assume it does not)."""
    return bool(getattr(env, "deterministic", False))


def set_log_dir(env: Env, path: str | Path) -> bool:
    """Point env's trial log at `path` if it keeps one; whether it does."""
    setter = getattr(env, "set_log_dir", None)
    if setter is None:
        return False
    setter(path)
    return True


def last_result(env: Env) -> Any:
    """The full result of env's last rollout, or None if it keeps none."""
    return getattr(env, "last", None)


def close(env: Env) -> None:
    """Release what env holds (a no-op for an environment that holds nothing)."""
    closer = getattr(env, "close", None)
    if closer is not None:
        closer()


def check_env(env: Env, rng: np.random.Generator | None = None, rollout: bool = True) -> None:
    """AssertionError naming the first way env breaks the protocol. With `rollout`, two short rollouts of the
    neutral pose are run (and, for a deterministic env, run again with the same seed to compare)."""
    assert tuple(env.joint_names) == JOINTS, f"joint_names {env.joint_names!r}: must be {JOINTS}"
    assert isinstance(env.dt, float) and env.dt > 0, f"dt {env.dt!r}: must be a float > 0 (s)"
    limits = np.asarray(env.morphology.limits_rad, dtype=float)
    neutral = np.asarray(env.morphology.neutral_rad, dtype=float)
    assert limits.shape == (4, 2) and neutral.shape == (4,), "morphology: limits_rad (4, 2) and neutral_rad (4,)"
    assert isinstance(getattr(env, "deterministic", None), bool), "deterministic: must be declared, a bool"
    params = inspect.signature(env.rollout).parameters
    assert list(params)[:2] == ["q", "rng"], f"rollout{inspect.signature(env.rollout)}: must take (q, rng)"
    if trial_by_trial(env):
        assert "on_trial" in params, "trial_by_trial: rollout must take on_trial="
    for name in ("set_log_dir", "close"):
        assert callable(getattr(env, name, None)) or not hasattr(env, name), f"{name}: must be a method"
    if not rollout:
        return
    q = np.broadcast_to(neutral, (2, 20, 4)).copy()
    seed = 7 if rng is None else int(rng.integers(2**31))
    out = env.rollout(q, np.random.default_rng(seed))
    assert isinstance(out, Rollouts), f"rollout returned {type(out).__name__}, not Rollouts"
    assert out.rewards.shape == (2,) and out.valid.shape == (2,), "rollout: rewards and valid need shape (H,)"
    assert len(out.info) == 2, "rollout: info needs one dict per rollout"
    for h in range(2):
        if out.valid[h]:
            assert np.isfinite(out.rewards[h]), f"rollout {h}: a valid trial needs a finite reward"
        else:
            assert out.info[h].get("reason"), f"rollout {h}: an invalid trial needs a reason (never reward 0)"
    if deterministic(env):
        again = env.rollout(q, np.random.default_rng(seed))
        assert np.array_equal(again.rewards, out.rewards, equal_nan=True), "deterministic: rollouts differ"


def command_path(q: np.ndarray, limits: np.ndarray, max_step: float) -> np.ndarray:
    """The commands every environment executes for targets q (H, T, 4), the robot as the simulator:
    clipped to the limits, each step's change at most max_step (rad), closed back to the first pose;
    (H, T + 1, 4), [:, 0] the starting pose."""
    q = np.clip(np.asarray(q, dtype=float), limits[:, 0], limits[:, 1])
    loop = np.concatenate([q, q[:, :1]], axis=1)
    out = np.empty_like(loop)
    out[:, 0] = loop[:, 0]
    for t in range(1, loop.shape[1]):
        out[:, t] = out[:, t - 1] + np.clip(loop[:, t] - out[:, t - 1], -max_step, max_step)
    return out


def split_overrides(overrides: dict[str, Any], *targets: type) -> list[dict[str, Any]]:
    """Distribute keyword overrides over dataclasses by field name; ValueError for unknown keys."""
    out: list[dict[str, Any]] = [{} for _ in targets]
    for key, value in overrides.items():
        for i, t in enumerate(targets):
            if key in {f.name for f in dataclasses.fields(t)}:
                out[i][key] = value
                break
        else:
            known = sorted({f.name for t in targets for f in dataclasses.fields(t)} - {"name"})
            raise ValueError(f"unknown environment option {key!r}; known: {', '.join(known)}")
    return out
