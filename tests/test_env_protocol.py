"""Every registered environment holds to learning.protocol.Env (the check, after Gymnasium's check_env, runs
each through two short rollouts); the check itself fails an environment that breaks the protocol."""

from __future__ import annotations

import numpy as np
import pytest

from chelonia.jobs.envs import ENVIRONMENTS, make
from hardware.emulator import ServoEmulator
from learning import protocol
from learning.protocol import JOINTS, Rollouts, check_env
from tests.hardware_world import robot


@pytest.mark.parametrize("name", [n for n in ENVIRONMENTS if n != "hardware"])
def test_every_simulated_environment_holds_to_the_protocol(name):
    env = make(name)
    check_env(env)
    assert protocol.deterministic(env) and not protocol.trial_by_trial(env)
    assert protocol.last_result(env) is not None  # the simulator keeps its last result (the crawl animation)
    assert protocol.set_log_dir(env, "unused") is False
    protocol.close(env)  # nothing to release: a no-op


def test_the_robot_holds_to_the_protocol_on_the_emulator(tmp_path):
    assert "hardware" in ENVIRONMENTS
    with ServoEmulator() as emu:
        env, _ = robot(emu, tmp_path / "log")
        try:
            check_env(env, rollout=False)  # the registry's robot, unconnected
            check_env(make("hardware", port=emu.port, log_dir=str(tmp_path / "log2")), rollout=False)
            check_env(env)  # connected, two trials on the emulated robot
            assert protocol.trial_by_trial(env) and not protocol.deterministic(env)
            assert protocol.set_log_dir(env, tmp_path / "elsewhere") is True
        finally:
            protocol.close(env)


class _Broken:
    joint_names = JOINTS
    dt = 0.05
    deterministic = True

    def __init__(self, **changes):
        self.morphology = make("sim:poppy").morphology
        self.__dict__.update(changes)

    def rollout(self, q, rng):
        return Rollouts(np.zeros(len(q)), np.array([True, False]), [{}, {}])  # an invalid trial without a reason


@pytest.mark.parametrize(
    "changes,needle",
    [
        ({"joint_names": ("a", "b", "c", "d")}, "joint_names"),
        ({"dt": 0}, "dt"),
        ({"deterministic": "yes"}, "deterministic"),
        ({"trial_by_trial": True}, "on_trial"),
        ({}, "reason"),
    ],
)
def test_the_check_names_what_an_environment_gets_wrong(changes, needle):
    with pytest.raises(AssertionError, match=needle):
        check_env(_Broken(**changes))
