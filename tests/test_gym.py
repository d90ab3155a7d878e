"""chelonia.gym: the simulated media as registered Gymnasium environments that pass Gymnasium's own
checker, an episode one gait trial whose reward is the simulator's for the same joint targets, on the
default design or one named by tag or folder; an invalid trial told apart; a clear error without
gymnasium; the example optimiser runs."""

import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import chelonia.gym as cgym  # noqa: E402
from learning.envs import make as make_sim  # noqa: E402
from learning.protocol import Rollouts  # noqa: E402
from tests.conftest import ROOT  # noqa: E402


@pytest.mark.parametrize("env_id", ["chelonia/Poppy-v0", "chelonia/Desert-v0"])
def test_each_medium_is_registered_and_passes_gymnasiums_check_env(env_id):
    assert env_id in gym.registry and sorted(cgym.IDS) == ["chelonia/Desert-v0", "chelonia/Poppy-v0"]
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings count as failures too
        check_env(env.unwrapped)
    assert env.action_space.shape == (40,) and env.observation_space.shape == (12,)
    assert env.spec.kwargs["env"] == cgym.IDS[env_id]


def test_targets_mode_passes_the_checker_and_spans_each_joints_limits():
    env = gym.make("chelonia/Poppy-v0", action="targets").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)
    lo, hi = env.limits[:, 0], env.limits[:, 1]
    assert np.allclose(env.targets(-np.ones(80)), np.tile(lo, (20, 1)))
    assert np.allclose(env.targets(np.ones(80)), np.tile(hi, (20, 1)))


def test_a_step_is_one_trial_with_the_simulators_reward_for_the_same_targets():
    env = gym.make("chelonia/Desert-v0")
    obs, info = env.reset(seed=3)
    action = np.random.default_rng(1).uniform(-0.3, 0.3, 40)
    obs, reward, terminated, truncated, info = env.step(action)
    assert terminated and not truncated and info["valid"] and info["distance_cm"] == reward
    # the same targets in the simulator, with the ground drawn by the same generator
    base = env.unwrapped
    q = base.targets(action)
    out = make_sim("sim:desert", base.morphology).rollout(q[None], np.random.default_rng(3))
    assert float(out.rewards[0]) == reward
    # the policy mode is the learners' periodic policy: theta in units of each joint's range
    span = base.limits[:, 1] - base.limits[:, 0]
    assert np.array_equal(q, base.policy.trajectories((action.reshape(4, 10) * span[:, None])[None])[0])
    # deterministic for a seed; the observation is the design's neutral pose and limits
    env.reset(seed=3)
    assert env.step(action)[1] == reward
    m = base.morphology
    assert np.allclose(obs, np.concatenate([m.neutral_rad, np.asarray(m.limits_rad)[:, 0], np.asarray(m.limits_rad)[:, 1]]))


def test_an_invalid_trial_gets_the_invalid_reward_and_says_why(monkeypatch):
    env = gym.make("chelonia/Poppy-v0", invalid_reward=-5.0)
    reason = "simulator: no quasi-static balance in a sub-step"
    monkeypatch.setattr(env.unwrapped.sim, "rollout", lambda q, rng: Rollouts([np.nan], [False], [{"reason": reason}]))
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(np.zeros(40))
    assert reward == -5.0 and terminated and info == {"valid": False, "reason": reason}
    with pytest.raises(ValueError, match="invalid_reward"):
        gym.make("chelonia/Poppy-v0", invalid_reward=float("nan"))


def test_a_design_by_tag_or_folder(design_home, tmp_path):
    import shutil

    source, tag = design_home
    home = tmp_path / "home"
    shutil.copytree(source, home)
    by_tag = gym.make("chelonia/Poppy-v0", design=tag[:6], home=home).unwrapped
    by_folder = gym.make("chelonia/Poppy-v0", design=home / "designs" / tag).unwrapped
    assert by_tag.design.tag == by_folder.design.tag == tag
    natator = cgym.load(None).with_fin("natator")
    other = gym.make("chelonia/Poppy-v0", design=natator).unwrapped
    assert other.design.tag != tag and other.morphology.fin_mm != by_tag.morphology.fin_mm
    with pytest.raises(Exception, match="not found"):
        gym.make("chelonia/Poppy-v0", design="deadbeef", home=home)


def test_without_gymnasium_the_import_fails_with_one_clear_line():
    code = "import sys; sys.modules['gymnasium'] = None; import chelonia.gym"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == "ImportError: chelonia.gym needs gymnasium: pip install 'chelonia[gym]'"


def test_the_example_runs_cma_es_and_random_search_against_it():
    proc = subprocess.run([sys.executable, "examples/gym_cma.py", "--generations", "2", "--popsize", "4"],
                          capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    assert last.startswith("chelonia/Poppy-v0: CMA-ES best") and "8 trials each" in last
