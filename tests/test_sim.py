"""The granular-media simulator: the physics a correct simulator shows (Li, Zhang & Goldman, Science 2013; docs/references.md)."""
import dataclasses
import json

import numpy as np
import pytest

from learning.envs import make
from learning.policy import PeriodicPolicy
from learning.sim.crawler import Crawler, QVError, SimConfig
from learning.sim.media import medium
from learning.sim.morphology import Morphology, default_morphology
from learning.sim.rft import GENERIC, POPPY_CP, POPPY_LP, alpha, plate_force
from chelonia.model.morphology import morphology_of

M = default_morphology()
FN = M.neutral_rad[0]
T = 20
RIGID = dict(servo=False, compliance=False)


def gait(phase=np.pi, amp_base=0.5, amp_fin=0.45, fin_offset=0.0, T=T):
    """Both sides alike: base sweeps a cos, fin rises and falls with the given phase lag."""
    t = np.arange(T)
    q = np.zeros((1, T, 4))
    q[0, :, 2] = q[0, :, 3] = amp_base * np.cos(4 * np.pi * t / T)
    q[0, :, 0] = q[0, :, 1] = np.clip(FN + fin_offset + amp_fin * np.sin(4 * np.pi * t / T + phase),
                                      M.limits_rad[0][0], M.limits_rad[0][1])
    return q


def random_gaits(H, seed=4, scale=0.3):
    pol = PeriodicPolicy(neutral=M.neutral_rad, limits=M.limits_rad)
    return pol.trajectories(np.random.default_rng(seed).standard_normal((H, 4, 10)) * scale)


def sim(q, med="poppy", morph=M, rng=None, **cfg):
    return Crawler(morph, medium(med) if isinstance(med, str) else med, SimConfig(**cfg)).simulate(q, rng)


# RFT ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("beta,gamma,ax,az", [(0, 90, 0.0, 1.0), (0, -90, 0.0, -0.25), (90, 0, 0.37, 0.037),
                                              (0, 0, 0.136, 0.375), (45, 0, 0.341, 0.363), (-45, 0, 0.165, 0.049)])
def test_sanity_values_of_the_generic_fit(beta, gamma, ax, az):
    got = alpha(np.radians(beta), np.radians(gamma))
    assert got == pytest.approx((ax, az), abs=2e-3)


def test_coefficient_tables_are_those_of_li_zhang_goldman_2013():
    # Table S2 of the supplement, A00 A10 B11 B01 B-11 | C11 C01 C-11 D10
    assert GENERIC.tolist() == [0.206, 0.169, 0.212, 0.358, 0.055, -0.124, 0.253, 0.007, 0.088]
    assert POPPY_LP.tolist() == [0.051, 0.047, 0.053, 0.083, 0.020, -0.026, 0.057, 0.000, 0.025]
    assert POPPY_CP.tolist() == [0.094, 0.092, 0.092, 0.151, 0.035, -0.039, 0.086, 0.018, 0.046]
    assert GENERIC[:5].sum() == pytest.approx(1.0)  # so zeta is alpha_z of a horizontal plate pushed down
    assert medium("poppy").zeta == pytest.approx(0.254) and medium("poppy", packing=1.0).zeta == pytest.approx(0.464)
    # desert: zeta = rho g (894 mu^3 - 386 mu^2 + 89 mu), rho 1.46 g/cm^3, mu 0.65: 2.01 N/cm^3
    assert medium("desert").zeta == pytest.approx(1460 * 9.81 * 140.30 * 1e-6, rel=1e-3)


def test_mirror_rule_for_motion_beyond_vertical():
    b, g = np.radians(20.0), np.radians(130.0)
    ax, az = alpha(b, g)
    ax2, az2 = alpha(-b, np.pi - g)
    assert az == pytest.approx(az2) and ax == pytest.approx(-ax2)


def test_the_element_law_matches_the_fit_in_the_plane():
    rng = np.random.default_rng(0)
    for _ in range(50):
        beta, gamma = rng.uniform(-np.pi / 2, np.pi / 2, 2)
        normal = np.array([-np.sin(beta), 0.0, np.cos(beta)])
        v = np.array([np.cos(gamma), 0.0, -np.sin(gamma)])
        f = plate_force(normal, v, 1.0, 1.0, 1.0)
        ax, az = alpha(beta, gamma)
        assert f == pytest.approx([-ax, 0.0, az], rel=5e-4, abs=1e-6)  # f23(1) of the fit is 0.9997


def test_force_magnitudes_of_the_plate_and_paddle_cases():
    zeta_lp = 0.254  # loose-packed poppy, N/cm^3
    plate = plate_force([0, 0, 1.0], [0, 0, -1.0], 1.0, 6 * 3, zeta_lp)  # 6 x 3 cm plate pushed 1 cm deep
    assert np.linalg.norm(plate) == pytest.approx(4.6, rel=0.1)
    paddle = plate_force([1.0, 0, 0], [1.0, 0, 0], 1.0, 3 * 2, zeta_lp)  # 3 cm wide, 2 deep: mean depth 1
    assert abs(paddle[0]) == pytest.approx(0.56, rel=0.1)


# the crawler --------------------------------------------------------------------------------------
def test_power_stroke_down_moves_forward_and_dragging_does_not():
    forward = sim(gait(np.pi)).reward[0]
    backward = sim(gait(0.0)).reward[0]
    drag = sim(gait(amp_fin=0.0, fin_offset=-0.4)).reward[0]  # fin held low: it drags through recovery
    assert forward > 2.0
    assert backward < -2.0
    assert drag < 0.1 * forward


def test_a_held_pose_adds_no_displacement_once_the_servos_have_settled():
    q = gait(np.pi)
    settle = np.concatenate([q, np.repeat(q[:, :1], 6, axis=1)], axis=1)  # back at the start, then held
    longer = np.concatenate([settle, np.repeat(q[:, :1], 6, axis=1)], axis=1)
    for cfg in ({}, RIGID):
        a, b = sim(settle, **cfg), sim(longer, **cfg)
        assert abs(a.reward[0] - b.reward[0]) < 1e-6, cfg
        assert np.abs(a.joints[0, -1] - q[0, 0]).max() < 1e-6  # and the joints are where they were told


def test_finer_time_steps_converge_to_the_same_displacement():
    q = gait(np.pi)
    r = [sim(q, substeps=n, grade=2.0).reward[0] for n in (2, 4, 8, 16)]
    d = np.abs(np.diff(r))
    assert d[2] < d[1] < d[0]
    assert d[2] < 0.01 * abs(r[-1])


def test_mirror_symmetric_gait_gives_no_yaw_and_no_drift():
    res = sim(gait(np.pi))
    assert abs(res.path[0, -1, 2]) < 1e-9 and abs(res.path[0, -1, 1]) < 1e-9
    one_sided = gait(np.pi)
    one_sided[0, :, 1] = M.limits_rad[1][1]  # right fin up: only the left fin works
    res = sim(one_sided)
    assert abs(res.path[0, -1, 2]) > 1e-3


@pytest.mark.parametrize("body, rel", [("planar", 1e-9), ("rigid6", 1e-6)])
def test_scaling_lengths_and_zeta_scales_the_displacement_exactly(body, rel):
    # rigid fins on ideal joints: the displacement is a pure length (the rigid body's Newton path is
    # not scale-free, so its balances agree to the solver's tolerance, not to the last bit)
    q = gait(np.pi)
    base = sim(q, body=body, **RIGID).reward[0]
    for s in (0.5, 2.0):
        med = medium("poppy")
        scaled = med.with_(zeta_factor=s**-3, grain_mm=med.grain_mm * s)
        r = sim(q, scaled, M.scaled(s), body=body, **RIGID).reward[0]
        assert r == pytest.approx(s * base, rel=rel)


def test_fin_shape_changes_the_reward():
    import chelonia.design as design

    rewards = {}
    for fin in ("caretta", "rectangle", "natator", "ellipse"):
        m = morphology_of(design.CrawlerDesign().with_fin(fin))
        rewards[fin] = sim(gait(np.pi), morph=m).reward[0]
    vals = np.array(list(rewards.values()))
    assert np.all(vals > 0)
    assert np.min(np.abs(vals[:, None] - vals[None, :]) + np.eye(4) * 1e9) > 1e-3 * vals.mean()


def test_a_pitched_fin_sweeps_differently_and_zero_pitch_is_the_paddle():
    import chelonia.design as design

    d = design.CrawlerDesign()
    assert morphology_of(d.with_updates({"fin.pitch_deg": "0"})) == morphology_of(d)
    m30 = morphology_of(d.with_updates({"fin.pitch_deg": "30"}))
    frame = np.asarray(m30.fin_frame).T
    assert frame[:, 2] @ frame[:, 1] == pytest.approx(0.0, abs=1e-12)  # still a rotation
    assert np.degrees(np.arccos(-frame[0, 2])) == pytest.approx(30.0)  # the normal tilted 30 deg from -x
    plain, pitched = sim(gait(np.pi)).reward[0], sim(gait(np.pi), morph=m30).reward[0]
    assert abs(pitched - plain) > 0.005 * abs(plain)


def test_stiff_ground_lets_the_fins_carry_the_body():
    res = sim(gait(np.pi, fin_offset=-0.3), "desert", rng=np.random.default_rng(0))
    poppy = sim(gait(np.pi, fin_offset=-0.3))
    assert res.belly_load.min() < 0.5 * res.belly_load.max()
    assert poppy.sinkage.min() < res.sinkage.min()  # the light lab bed lets the belly sink more


def test_batch_equals_one_by_one():
    q = random_gaits(5, seed=3, scale=0.2)
    batch = sim(q).reward
    single = np.array([sim(q[i:i + 1]).reward[0] for i in range(5)])
    assert np.allclose(batch, single, atol=1e-12, rtol=0)


def test_desert_ground_is_drawn_from_the_rollout_rng():
    q = np.repeat(gait(np.pi), 3, axis=0)
    a = sim(q, "desert", rng=np.random.default_rng(1)).reward
    b = sim(q, "desert", rng=np.random.default_rng(1)).reward
    c = sim(q, "desert", rng=np.random.default_rng(2)).reward
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.ptp(a) > 0  # three rollouts, three patches of ground


def test_bad_trajectories_are_refused_with_a_clear_error():
    q = gait(np.pi)
    bad = q.copy()
    bad[0, 3, 2] = 2.0
    with pytest.raises(QVError, match=r"q\[0, 3, 2\] = 2.0000 rad: outside the base_left limits"):
        sim(bad)
    nan = q.copy()
    nan[0, 1, 0] = np.nan
    with pytest.raises(QVError, match="must be finite"):
        sim(nan)
    with pytest.raises(QVError, match="shape"):
        sim(q[0])


def test_every_poppy_sub_step_is_solved_and_desert_failures_are_invalid_trials():
    q = random_gaits(40)
    res = sim(q)
    assert res.converged.all() and res.residual.max() <= SimConfig().tol
    env = make("sim:desert")
    out = env.rollout(q, np.random.default_rng(5))
    for ok, info in zip(out.valid, out.info):
        assert ok == (info["worst_balance"] <= 0.02)
        assert ok or "no quasi-static balance" in info["reason"]
    assert out.valid.mean() > 0.5


# environments -------------------------------------------------------------------------------------
def test_make_builds_the_sim_environments_with_overrides():
    env = make("sim:desert", day="day2", substeps=1, belly_mu=0.6, cohesion=False)
    assert env.medium.moisture_pct == 1.59 and env.config.substeps == 1 and env.medium.belly_mu == 0.6
    assert not env.medium.cohesion and env.dt == M.step_s
    out = env.rollout(gait(np.pi), np.random.default_rng(0))
    info = out.info[0]
    assert out.rewards.shape == (1,) and info["sim_version"] == env.version
    assert np.shape(info["commanded_rad"]) == (T + 1, 4) and np.shape(info["reached_rad"]) == (T + 1, 4)
    assert np.shape(info["torque_nm"]) == (T, 4) and info["energy_j"] > 0
    with pytest.raises(ValueError, match="unknown environment option 'wetness'"):
        make("sim:poppy", wetness=3)
    with pytest.raises(ValueError, match="env 'sim:moon'"):
        make("sim:moon")
    with pytest.raises(ValueError, match=r"moisture_pct = 120: must be in \[0, 100\]"):
        make("sim:desert", moisture_pct=120)


def test_the_default_morphology_is_that_of_the_default_design():
    from chelonia.design import CrawlerDesign

    got = json.loads(json.dumps(morphology_of(CrawlerDesign()).to_json()))
    assert got == json.loads(json.dumps(default_morphology().to_json()))
    assert Morphology.from_json(default_morphology().to_json()) == default_morphology()


def test_an_old_morphology_file_loads_as_rigid_fins_on_ideal_joints():
    old = {k: v for k, v in default_morphology().to_json().items()
           if k not in ("fin_clamp_mm", "fin_layers", "servo", "step_s", "max_step_rad", "fin_mount_mm", "fin_horn_mm")}
    m = Morphology.from_json(old)
    assert m.servo is None and m.fin_layers == ()
    env = make("sim:poppy", m)
    assert not env.config.servo
    assert env.rollout(gait(np.pi), np.random.default_rng(0)).valid.all()


def test_elements_span_the_extent_of_their_second_moments():
    from shapely.geometry import MultiPolygon, Polygon, box

    from learning.sim.crawler import equivalent_extent, raster

    assert equivalent_extent(box(0, 0, 2, 1)) == pytest.approx((2.0, 1.0))  # a rectangle: its sides
    triangle = Polygon([(0, 0), (2, 0), (0, 1)])  # a right triangle with legs 2 and 1: var x = 2^2 / 18
    assert equivalent_extent(triangle) == pytest.approx((np.sqrt(12 * 4 / 18), np.sqrt(12 / 18)))
    frame = box(0, 0, 4, 4).difference(box(1, 1, 3, 3))  # a hole counts negative
    assert equivalent_extent(frame)[0] == pytest.approx(np.sqrt(12 * (256 - 16) / 144))
    two = MultiPolygon([box(0, 0, 1, 1), box(3, 0, 4, 1)])
    assert equivalent_extent(two)[0] == pytest.approx(np.sqrt(1 + 12 * 2.25))
    fin = Polygon(np.asarray(M.fin_mm) * 0.1)
    pts, areas, sizes = raster(fin, 6, 5)
    assert areas.sum() == pytest.approx(fin.area) and np.all(sizes > 0)


def test_the_morphology_is_refused_without_its_numbers():
    with pytest.raises(ValueError, match="step_s"):
        dataclasses.replace(M, step_s=0.0)
    with pytest.raises(ValueError, match="mass_kg"):
        dataclasses.replace(M, mass_kg=-1.0)


def test_the_first_compile_is_announced_and_a_cached_load_is_not():
    from learning.sim.crawler import COMPILE_NOTICE, compile_kernels

    said: list[str] = []
    compile_kernels(notice=said.append, after_s=60.0)  # from numba's cache: a fraction of a second
    assert said == []
    compile_kernels(notice=said.append, after_s=0.0)  # anything slower than after_s is announced, then timed
    assert said[0] == COMPILE_NOTICE and said[1].startswith("compiled in ") and len(said) == 2
