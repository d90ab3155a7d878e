"""The one kinematics (learning.sim.kinematics) against the simulator's compiled element placement
(kernel.limb), point by point, and against the chain's geometry (rotations keep lengths, mirror symmetry)."""

import numpy as np
import pytest

from learning.protocol import JOINTS
from learning.sim import kernel
from learning.sim.kinematics import arm_points, fin_points, limb_frames, limb_geometry
from learning.sim.morphology import default_morphology

M = default_morphology()


@pytest.mark.parametrize("side", ["left", "right"])
def test_fin_points_are_where_the_kernel_puts_each_fin_element(side):
    rng = np.random.default_rng(3)
    lo, hi = np.asarray(M.limits_rad).T
    q = rng.uniform(lo, hi, size=(5, 4))
    pts = np.asarray(M.fin_mm, dtype=float)[::17]
    got = fin_points(M, q, pts, side)
    geo, j = limb_geometry(M), ("left", "right").index(side)
    F, rb, rf = np.empty(15), np.empty((3, 3)), np.empty((3, 3))
    p, n, g, none = np.empty(3), np.empty(3), np.empty((3, 2)), np.zeros(0)
    for f in range(len(q)):
        kernel.limb_frame(geo, q[f, j], q[f, 2 + j], F, rb, rf)
        for i, loc in enumerate(pts):
            kernel.limb(geo, F, j, np.ascontiguousarray(loc), none, 0, none, none, p, n, g)
            np.testing.assert_allclose(got[f, i], p, atol=1e-9)


def test_the_chain_keeps_lengths_and_the_right_limb_mirrors_the_left():
    q = np.array([[0.3, 0.3, -0.2, -0.2], [-0.5, -0.5, 0.4, 0.4]])
    fr = limb_frames(M, q[:, 0], q[:, 2])
    for R in fr.rotation:
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(fr.joint_mm, axis=1), np.linalg.norm(M.fin_joint_mm))
    left, right = fin_points(M, q, M.fin_mm, "left"), fin_points(M, q, M.fin_mm, "right")
    np.testing.assert_allclose(right, left * [1, -1, 1])
    arm = arm_points(M, q, "left")
    np.testing.assert_allclose(arm[:, 0], np.broadcast_to(M.shoulder_mm, (2, 3)))


def test_turning_the_base_joint_swings_the_fin_joint_about_the_base_axis():
    fr0, fr1 = limb_frames(M, 0.0, 0.0), limb_frames(M, 0.0, 0.5)
    axis = np.asarray(M.base_axis) / np.linalg.norm(M.base_axis)
    # the component along the axis stays, the rest turns by 0.5 rad
    np.testing.assert_allclose(fr0.joint_mm[0] @ axis, fr1.joint_mm[0] @ axis, atol=1e-9)
    a, b = fr0.joint_mm[0] - (fr0.joint_mm[0] @ axis) * axis, fr1.joint_mm[0] - (fr1.joint_mm[0] @ axis) * axis
    assert np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)) == pytest.approx(0.5)


def test_the_joint_order_is_one_literal():
    import hardware.horns
    import hardware.options
    import hardware.robot
    import learning.envs
    import learning.sim.morphology

    assert JOINTS == ("fin_left", "fin_right", "base_left", "base_right")
    for module in (hardware.horns, hardware.options, hardware.robot, learning.envs, learning.sim.morphology):
        assert module.JOINTS is JOINTS
