"""The six-degree-of-freedom body (`SimConfig(body="rigid6")`): it rests level, pitches onto its rear
edge when the fins lift its front, plows with its rim, keeps a symmetric gait straight, and its
balance has an exact Jacobian."""
from __future__ import annotations

import numpy as np
import pytest

import learning.sim.kernel as K
from learning.envs import make
from learning.sim.crawler import Crawler, SimConfig
from learning.sim.media import medium
from learning.sim.morphology import default_morphology
from tests.sim_systems import substep_system

M = default_morphology()
STIFF = {"heterogeneity": False, "cohesion": False}  # homogeneous dry sand: the fins can carry the body


def press_down(T: int = 12) -> np.ndarray:
    """Both fins pressed from neutral to their lowest angle, the base joints still."""
    q = np.tile(np.asarray(M.neutral_rad), (1, T, 1))
    q[0, :, 0] = q[0, :, 1] = np.linspace(M.neutral_rad[0], M.limits_rad[0][0], T)
    return q


def corner_heights(pose: np.ndarray, x: float) -> float:
    """Height (cm) of the belly's centre line at body x (cm) for a pose (x, y, h, roll, pitch, yaw)."""
    return pose[2] - np.sin(pose[4]) * x


def test_a_body_at_rest_lies_level_at_its_static_sinkage():
    c = Crawler(M, medium("poppy"), SimConfig(body="rigid6"))
    res = c.simulate(np.tile(np.asarray(M.neutral_rad), (1, 4, 1)))
    sink = c.weight / (c.medium.zeta * c.belly_area)
    assert np.abs(res.pose[0, :, 3:5]).max() < 1e-4  # rad
    assert res.pose[0, -1, 2] == pytest.approx(-sink, rel=0.05)
    assert res.belly_load[0, -1] == pytest.approx(c.weight, rel=1e-6)


def test_a_body_placed_on_rough_ground_settles_onto_it_before_it_moves():
    # the desert's surface varies by millimetres under the belly: placed level at its static sinkage the
    # body is buried in places and clear in others; it first comes to rest, tilted, its weight on its belly
    c = Crawler(M, medium("desert"), SimConfig(body="rigid6"))
    res = c.simulate(np.tile(np.asarray(M.neutral_rad), (4, 3, 1)), np.random.default_rng(0))
    start = res.pose[:, 0]
    assert np.abs(start[:, 3:5]).max() > np.radians(0.3)  # tilted to the ground it lies on
    sink = c.weight / (c.medium.zeta * c.belly_area)
    assert np.abs(start[:, 2] + sink).max() > 0.05  # cm: not where it was placed
    assert np.all(res.residual <= 0.02)
    # at rest on its belly (and its apex or rim where the ground rises to them), the fins unloaded
    np.testing.assert_allclose(res.belly_load[:, 0] + res.hull_force[:, 0, 2], c.weight, rtol=1e-2)
    assert np.abs(res.fin_force[:, 0]).max() < 1e-2 * c.weight
    np.testing.assert_allclose(res.pose[:, -1, 2:5], start[:, 2:5], atol=2e-3)  # and stays there (cm, rad)


def test_random_desert_gaits_find_their_balance():
    # the benchmark's random gaits (benchmarks/results.md, "The body in the ground": 197 of 200 valid); the
    # bodies these would lose are lifted onto their fins or tipped onto an edge, and must fall back
    from benchmarks.sim import trajectories

    out = make("sim:desert", body="rigid6").rollout(trajectories(24, seed=7, scale=0.3), np.random.default_rng(0))
    assert out.valid.sum() >= 23


def test_fins_that_lift_the_front_pitch_the_body_onto_its_rear_edge():
    q = press_down()
    rigid = make("sim:desert", body="rigid6", **STIFF)
    planar = make("sim:desert", body="planar", **STIFF)
    assert rigid.rollout(q, np.random.default_rng(0)).valid[0]
    assert planar.rollout(q, np.random.default_rng(0)).valid[0]
    b = -3  # the fins nearly at their lowest, still moving
    pose = rigid.last.pose[0, b]
    x0, x1 = np.asarray(M.belly_mm)[:, 0].min() / 10, np.asarray(M.belly_mm)[:, 0].max() / 10
    assert np.degrees(pose[4]) < -3.0  # nose up (REP 103: pitch > 0 lowers the nose)
    assert corner_heights(pose, x0) < 0.0 < corner_heights(pose, x1)  # rear edge in the sand, front out
    assert rigid.last.belly_load[0, b - 1] > 0.2 * rigid.crawler.weight  # the rear carries load
    # the planar body cannot pitch: it is lifted whole onto its fins
    assert np.all(planar.last.pose[0, :, 3:5] == 0.0)
    assert planar.last.belly_load[0, b - 1] == pytest.approx(0.0, abs=1e-6)


def test_a_mirror_symmetric_gait_gives_no_roll_yaw_or_drift():
    T = 20
    t = np.arange(T)
    q = np.zeros((1, T, 4))
    q[0, :, 2] = q[0, :, 3] = 0.5 * np.cos(4 * np.pi * t / T)
    q[0, :, 0] = q[0, :, 1] = np.clip(M.neutral_rad[0] + 0.45 * np.sin(4 * np.pi * t / T + np.pi), *M.limits_rad[0])
    res = Crawler(M, medium("poppy"), SimConfig(body="rigid6")).simulate(q)
    assert abs(res.reward[0]) > 0.5
    assert np.abs(res.pose[0, :, 3]).max() < 1e-9  # roll
    assert np.abs(res.pose[0, :, 5]).max() < 1e-9 and np.abs(res.pose[0, :, 1]).max() < 1e-9  # yaw, lateral
    assert np.abs(res.pose[0, :, 4]).max() > 1e-4  # it does pitch


@pytest.mark.parametrize("motion", [(-0.2, 0.0), (0.0, 0.2), (0.0, -0.2)])
def test_the_rim_plows_on_its_leading_faces_only(motion):
    c = Crawler(M, medium("poppy", **STIFF), SimConfig(body="rigid6"))
    S = substep_system(c, np.asarray(M.neutral_rad), np.zeros(4), uh=-0.15)  # sunk 1.5 mm: the rim is in the sand
    X = S.cold * S.scale
    X[3] = -0.15
    X[:2] = motion  # the body slides 2 mm (back or sideways; its front edge is the apex's hinge, no rim)
    fv, jf = np.empty(3), np.empty((3, 3))
    rim = [i for i in range(S.ne) if S.el[i, K.C_SIDE] == K.RIM]
    assert rim
    force, ahead, behind = np.zeros(3), 0.0, 0.0
    for i in rim:
        K.solved_element(S.el, i, X, np.zeros(4), S.m, S.par, S.par[K.P_EPS], fv, jf)
        facing = S.el[i, K.C_E2:K.C_E2 + 2] @ np.asarray(motion) / 0.2
        if facing > 0.1:  # faces into the motion
            ahead += np.linalg.norm(fv)
        elif facing < -0.1:  # faces away from it
            behind += np.linalg.norm(fv)
        force += fv
    assert ahead > 0.0 and behind < 0.05 * ahead  # the rule is a step smoothed over the regulariser
    assert force[:2] @ np.asarray(motion) < 0.0  # the rim resists the motion
    assert len(Crawler(M, medium("poppy"), SimConfig(body="planar")).hull) == len(c.apex_pts)  # planar: no rim


@pytest.mark.parametrize("name", ["poppy", "desert"])
def test_the_rigid_body_jacobian_is_the_derivative_of_its_balance(name):
    c = Crawler(M, medium(name, heterogeneity=False), SimConfig(body="rigid6"))
    rng = np.random.default_rng(3)
    for _ in range(3):
        S = substep_system(c, np.asarray(M.neutral_rad) + rng.normal(0, 0.3, 4), rng.normal(0, 0.1, 4),
                           att=rng.normal(0, 0.1, 2))
        X, _, _ = S.solve()
        Xp = X + rng.normal(0, 0.05, S.nu) * S.scale
        _, J = S.residual(Xp)
        for j in range(S.nu):
            h = np.zeros(S.nu)
            h[j] = 1e-6 * S.scale[j]
            numeric = (S.residual(Xp + h)[0] - S.residual(Xp - h)[0]) / (2 * h[j])
            assert J[:, j] == pytest.approx(numeric, rel=2e-3, abs=2e-4 * np.abs(numeric).max() + 1e-9)


def test_the_balance_includes_the_three_moments():
    # at a solved sub-step of a tilted body, the moments of every force about the origin vanish
    c = Crawler(M, medium("desert", **STIFF), SimConfig(body="rigid6", servo=False, compliance=False))
    S = substep_system(c, np.asarray(M.neutral_rad) + np.array([-0.4, -0.2, 0.1, 0.0]), np.array([-0.05, -0.02, 0, 0]),
                       att=(0.02, -0.03))
    X, n, _ = S.solve()
    assert n < 1e-8
    fv, jf, bv = np.empty(3), np.empty((3, 3)), np.empty(3)
    moment = np.zeros(3)
    for i in range(S.ne):
        K.solved_element(S.el, i, X, X[K.J0:K.M0], S.m, S.par, S.par[K.P_EPS], fv, jf)
        moment += np.cross(S.el[i, K.C_PM:K.C_PM + 3], fv)
    dc = (S.belly[:, K.B_SURF] - S.belly[:, K.B_Z] - X[3] - S.par[K.P_COS_PITCH] * S.belly[:, K.B_Y] * X[4]
          + S.belly[:, K.B_X] * X[5])
    N = np.array([S.belly[p, K.B_KA] * K.immersed_depth(dc[p], S.belly[p, K.B_W1], S.belly[p, K.B_W2])[0]
                  for p in range(len(S.belly))])
    K.belly_at(X, S.belly, S.par, bv)
    assert N.sum() == pytest.approx(bv[0])
    for p in range(len(S.belly)):  # support and friction of each belly element
        r = S.belly[p, [K.B_X, K.B_Y, K.B_Z]]
        dx, dy, _ = K._body_motion(X, *r, S.par[K.P_COS_PITCH], S.par[K.P_SIN_PITCH], S.par[K.P_UH_LAST], True)
        slide = np.hypot(np.hypot(dx, dy), S.par[K.P_EPS])
        moment += np.cross(r, [-S.par[K.P_MU] * N[p] * dx / slide, -S.par[K.P_MU] * N[p] * dy / slide, N[p]])
    moment += np.cross(S.par[K.P_COM_L:K.P_COM_L + 3], [0.0, 0.0, -c.weight])
    assert np.abs(moment).max() < 1e-6 * c.weight * c.length_cm


def test_the_body_and_its_options_are_checked():
    with pytest.raises(ValueError, match=r"body = 'tank': must be one of rigid6, planar"):
        make("sim:poppy", body="tank")
    with pytest.raises(ValueError, match=r"fin_force_scale = -1: must be a number in \[0.001, 1000\]"):
        make("sim:poppy", fin_force_scale=-1)
    assert make("sim:poppy", body="planar").version == "2" and make("sim:poppy").version == "5"


def test_the_servo_draws_its_datasheet_currents_at_stall_and_at_no_load():
    s = M.servo
    from dataclasses import replace

    s = replace(s, no_load_current_a=0.18)  # XL-320 e-manual: 114 rpm at 7.4 V, 0.18 A
    assert s.power(0.0, s.no_load_speed) == pytest.approx(s.supply_v * 0.18)
    assert s.power(s.stall_torque, 0.0) == pytest.approx(s.supply_v * s.stall_current)
    assert s.power(0.0, 0.0) == 0.0
    with pytest.raises(ValueError, match="no_load_current_a"):
        replace(s, no_load_current_a=2.0)
