"""Every learner through a robot run whose trial stays invalid (its marker is lost on every
attempt), a kill in the next iteration, and a resume that finishes the run: HardwareEnv on the
servo emulator (tests/hardware_world.py)."""
import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")
pytest.importorskip("cv2")

from chelonia.store.ledger import Ledger  # noqa: E402
from chelonia.jobs.loop import LedgerLog  # noqa: E402
from learning.algos import ALGORITHMS  # noqa: E402
from learning.runner import Runner, RunSpec  # noqa: E402
from tests.test_hardware import emu, robot  # noqa: E402,F401  (emu is a fixture)


class Killed(Exception):
    pass


@pytest.mark.parametrize("algo", ALGORITHMS)
def test_a_trial_that_stays_invalid_then_a_kill_then_a_resume(algo, emu, tmp_path):  # noqa: F811
    ledger = Ledger(tmp_path / "home")
    ledger.add_run("hw", "fa9958e9495c", "hardware", algo, {"rollouts": 4}, 3, 2, 4)
    spec = RunSpec(algo, {"rollouts": 4}, iterations=2, rollouts=4, seed=3, retries=2)
    env, world = robot(emu, tmp_path)
    probe = Runner(spec, env, LedgerLog(Ledger(tmp_path / "probe"), "none"))  # what the run will ask first
    q1 = probe.policy.trajectories(probe.algo.ask(probe.rng, 4)[1][None])[0]
    cursed = env.plan(q1)[1:]  # the goals of the run's second trial, as the camera's world sees them

    trial = {"n": 0}

    def lose_the_second_trajectory(goals):  # on every attempt, in the first iteration (its 7 trials)
        return trial["n"] < 7 and goals.shape == cursed.shape and np.array_equal(goals, cursed)

    world.lose_marker_when = lose_the_second_trajectory

    def kill(n):
        trial["n"] = n
        if n == 9:  # the third trial of the second iteration
            raise Killed

    world.on_reset = kill
    with pytest.raises(Killed):
        try:
            Runner(spec, env, LedgerLog(ledger, "hw")).run()
        finally:
            env.close()
    first = [r for r in ledger.rollouts("hw", 0) if r["n"] == 1]
    assert [r["attempt"] for r in first] == [0, 1, 2] and not any(r["valid"] for r in first)
    assert all(r["reward"] is None for r in first) and any("marker" in r["reason"] for r in first)
    assert len(ledger.iterations("hw")) == 1 and len(ledger.rollouts("hw", 1)) <= 2  # logged before the kill

    env, world = robot(emu, tmp_path / "again")
    resumed = Runner(spec, env, LedgerLog(ledger, "hw"))
    try:
        assert resumed.start == 1  # the learner's state after the iteration with the invalid trial loads
        resumed.run()
    finally:
        env.close()
    its = ledger.iterations("hw")
    assert [it["k"] for it in its] == [0, 1]
    final = {r["n"]: r for r in ledger.rollouts("hw", 1)}  # the last attempt of each trial
    assert sorted(final) == [0, 1, 2, 3, 4]
    assert all(r["valid"] or r["attempt"] == spec.retries for r in final.values())  # done, or its retries spent
