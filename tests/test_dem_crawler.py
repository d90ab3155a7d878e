"""The DEM crawler's coupling: the pose solver's math on analytic grounds (no LIGGGHTS), then the
coupling on a tiny particle bed (LIGGGHTS; skipped when it is absent unless CHELONIA_REQUIRE_TOOLS=1).

The solver's and the hold measure's tests were run once with a sign or a projection broken on purpose
and failed: the moment arm's sign in `pose.wrench` (5 tests fail), the weight's sign in
`pose.weight_wrench` (4), the correction's sign in `pose.step` (4), the body's heading left out of the
hold measure's projection (1). The particle tests check the same coupling end to end: settling (the
grains carry the body, level, at the surface) and a pushed body (forward, drag / load ~ mu)."""
from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from shapely.geometry import Polygon

from benchmarks.dem_crawler import immersed_sweep, main
from learning.dem.body_mesh import BodyMesh, area_moments, body_mesh, ground_stiffness
from learning.dem.geometry import rotation_matrix, sheet
from learning.dem.pose import (Balance, Pose, apply_screw, level, log_rotation, relative, rotvec, screw, solve,
                               weight_wrench, wrench)
from learning.dem.strokes import G, Limb
from learning.sim.morphology import default_morphology

RNG = np.random.default_rng(3)


# --- pure math ------------------------------------------------------------------------------------

def test_screw_reproduces_any_rigid_motion():
    for _ in range(20):
        R = rotvec(RNG.normal(size=3) * 0.5)
        t = RNG.normal(size=3) * 0.05
        turn, slide = screw(R, t, 0.1)
        p = RNG.normal(size=(7, 3)) * 0.1
        assert np.allclose(apply_screw(turn, slide, p), p @ R.T + t, atol=1e-12)
        # the slide runs along the turn's axis, so superposing them in either order is the same motion
        if turn is not None and slide is not None:
            assert abs(abs(np.dot(slide.velocity, turn.axis)) - np.linalg.norm(slide.velocity)) < 1e-12


def test_relative_and_rotation_log():
    A, B = rotvec([0.1, -0.2, 0.3]), rotvec([-0.3, 0.1, 0.2])
    a, b = np.array([0.1, 0.0, 0.02]), np.array([0.12, 0.01, 0.0])
    Q, t = relative(A, a, B, b)
    p = RNG.normal(size=(5, 3))
    assert np.allclose((p @ A.T + a) @ Q.T + t, p @ B.T + b)
    w = np.array([0.2, -0.4, 0.1])
    assert np.allclose(log_rotation(rotvec(w)), w)


def test_wrench_moment_sign():
    # +z force at +x about the origin turns the body about -y (nose up: pitch < 0 in this frame)
    w = wrench(np.array([[0.1, 0.0, 0.0]]), np.array([[0.0, 0.0, 1.0]]), np.zeros(3))
    assert np.allclose(w, [0, 0, 1, 0, -0.1, 0])


def winkler_coulomb(body: BodyMesh, pose0: Pose, k_area: float, mu: float, eps: float, push=np.zeros(6)):
    """An analytic ground for the solver: the belly on Winkler springs at a 5 x 4 grid of points
    (stress k_area x depth, the RFT depth law) and regularised Coulomb friction mu N tanh(slip / eps)
    opposing each point's horizontal motion; returns run(u) -> (residual (6,), pose)."""
    corners = np.array([[x, y, 0.0] for x in np.linspace(-0.036, 0.036, 5) for y in np.linspace(-0.0225, 0.0225, 4)])
    area = body.belly_area / len(corners)

    def run(u):
        pose = pose0.moved(u, body.com)
        p = pose.world(corners)
        n = k_area * area * np.maximum(-p[:, 2], 0.0)
        slip = p[:, :2] - pose0.world(corners)[:, :2]
        fxy = -mu * n[:, None] * np.tanh(slip / eps)
        f = np.column_stack([fxy, n])
        return wrench(p, f, pose.world(body.com)) + weight_wrench(body.mass_kg) + push, pose

    return run


def plate(mass=0.2, com=(0.0, 0.0, 0.01)) -> BodyMesh:
    L, W = 0.08, 0.06
    outline = np.array([(-L / 2, -W / 2), (L / 2, -W / 2), (L / 2, W / 2), (-L / 2, W / 2)])
    return BodyMesh(sheet(Polygon(outline), 0.02), np.zeros((0, 3, 3)), np.zeros((0, 3)), Limb.of(default_morphology()),
                    np.asarray(com, float), mass, L * W, area_moments(outline, np.asarray(com[:2])))


@pytest.mark.parametrize("zeta, grain", [(0.254, 1e-3), (2.0, 1e-3), (1e4, 1e-7)])  # poppy, desert, and the
def test_solver_settles_to_the_static_sinkage(zeta, grain):  # stiff-ground limit (stiff, fine grains)
    body = plate(com=(0.01, 0.0, 0.01))  # off-centre: the body must tilt forward to balance
    k_area = zeta * 1e6
    k0 = ground_stiffness(body, zeta, 0.3, grain)
    run = winkler_coulomb(body, level(0.0), k_area, 0.3, 1e-3)
    bal = Balance(body.weight, body.length, tol=1e-6, max_shift=0.01, max_turn=0.1)
    fit = solve(run, np.zeros(6), k0, bal, 60)
    assert fit.converged
    pose = fit.result
    sink = body.weight / (k_area * body.belly_area)
    # the belly's centre sinks by W / (k A) whatever the tilt (the springs' mean depth)
    assert np.isclose(-pose.o[2], sink, rtol=1e-3)
    # the nose goes down (pitch > 0) so the springs' centre of pressure comes under the centre of mass
    assert pose.coordinates()[4] > 0
    if zeta > 1e3:  # the stiff-ground limit: a rigid floor, no sinkage, no tilt
        assert sink < 1e-5 and abs(pose.coordinates()[4]) < 1e-3


def test_solver_pushed_body_slides_as_coulomb_says():
    body = plate()
    k0 = ground_stiffness(body, 0.254, 0.3, 1e-3)
    bal = Balance(body.weight, body.length, tol=1e-6, max_shift=0.01, max_turn=0.1)
    W = body.weight
    below = solve(winkler_coulomb(body, level(0.0), 0.254e6, 0.3, 1e-3, push=np.array([0.15 * W, 0, 0, 0, 0, 0])),
                  np.zeros(6), k0, bal, 80)
    assert below.converged
    # held by friction: the belly slides by the regularisation length's share atanh(0.5) eps, forward
    # (the push's moment pitches it, which moves no belly point sideways)
    dx = below.result.o[0]
    assert 0 < dx < 1e-3 and np.isclose(dx, np.arctanh(0.5) * 1e-3, rtol=0.05)
    above = solve(winkler_coulomb(body, level(0.0), 0.254e6, 0.3, 1e-3, push=np.array([0.45 * W, 0, 0, 0, 0, 0])),
                  np.zeros(6), k0, bal, 10)
    # beyond mu W no balance: it keeps sliding forward, far past the friction's build-up length
    assert not above.converged
    ux = [u[0] for u, _ in above.history]
    assert above.u[0] > 5e-3 and np.all(np.diff(ux) > 0) and abs(above.u[1]) < 1e-9


def test_body_mesh_of_the_design():
    m = default_morphology()
    body = body_mesh(m, 0.02, 0.01)
    assert body.hull[..., 2].min() == pytest.approx(0.0)
    assert np.isclose(body.hull[..., 2].max(), max(m.shoulder_mm[2], m.apex_length_mm * np.sin(np.radians(
        m.apex_upturn_deg))) * 1e-3)
    A, b = body.fin_pose(0.0, 0.0, "left")
    Ar, br = body.fin_pose(0.0, 0.0, "right")
    assert np.allclose(br, b * [1, -1, 1]) and b[1] > 0
    # lowering the fin joint (negative) puts the fin deeper
    assert body.fins_lowest(np.array([-0.5, -0.5, 0, 0])) < body.fins_lowest(np.array([0.3, 0.3, 0, 0]))
    assert np.isclose(body.mass_kg * G, body.weight)


def test_hold_measure_reads_holding_and_slipping():
    body = body_mesh(default_morphology(), 0.02, 0.01)
    qa, qb = np.array([-0.6, -0.6, 0.3, 0.3]), np.array([-0.6, -0.6, 0.0, 0.0])  # fins down, swept back
    still = level(0.0)
    w, rel, world = immersed_sweep(body, qa, qb, still, still, 0.0)
    assert w > 0 and rel > 0 and np.isclose(world, rel)  # body still: the fins slip by their whole sweep
    ahead = Pose(np.eye(3), np.array([rel, 0.0, 0.0]))
    _, rel2, world2 = immersed_sweep(body, qa, qb, still, ahead, 0.0)
    assert np.isclose(rel2, rel) and abs(world2) < 1e-9  # the body advanced by the sweep: they held
    turned = Pose(rotation_matrix((0, 0, 1), np.pi), np.zeros(3))  # heading back: the sweep is along -x in the world
    _, rel3, _ = immersed_sweep(body, qa, qb, turned, turned, 0.0)
    assert np.isclose(rel3, rel)


# --- the coupling in particles (LIGGGHTS) -------------------------------------------------------

def _liggghts():
    if shutil.which(os.environ.get("CHELONIA_LIGGGHTS", "liggghts")) is None:
        if os.environ.get("CHELONIA_REQUIRE_TOOLS") == "1":
            pytest.fail("CHELONIA_REQUIRE_TOOLS=1 but LIGGGHTS is not installed")
        pytest.skip("LIGGGHTS not installed")


@pytest.fixture(scope="module")
def tiny_bed():
    _liggghts()
    from learning.dem.deck import Box
    from learning.dem.grains import POPPY, CoarseGraining
    from learning.dem.simulation import Workspace, pour

    with Workspace() as ws:
        yield ws, pour(ws, POPPY, CoarseGraining(10.0), Box(-0.06, 0.16, -0.06, 0.06, 0.035))


def test_dem_body_settles_on_a_flat_bed(tiny_bed):
    from learning.dem.crawler import CrawlSetup, crawl

    ws, bed = tiny_bed
    body = plate()
    run = crawl(ws, bed, body, np.zeros((1, 4)), CrawlSetup(settle_iterations=8, tol=0.15), name="settle")
    s = run.stretches[0]
    assert s.phase == "settle" and s.converged
    # the grains carry the weight, and the belly rests within a grain of the bed's surface, level
    assert abs(s.hull_force[2]) > 0.3 * body.weight
    assert abs(s.pose1[2] - bed.state.surface) < 10e-3
    assert np.degrees(np.abs(s.pose1[3:5])).max() < 5.0


def test_dem_pushed_body_slides_forward(tiny_bed):
    from learning.dem.crawler import CrawlSetup, crawl

    ws, bed = tiny_bed
    body = plate()
    mu = bed.grains.wall_friction
    q = np.zeros((3, 4))  # two stretches with the body pushed
    pushed = crawl(ws, bed, body, q, CrawlSetup(settle_iterations=8, iterations=2, tol=0.15),
                   external=np.array([2.0 * mu * body.weight, 0, 0, 0, 0, 0]), name="push")
    gait = pushed.gait
    dx = gait[-1].pose1[0] - gait[0].pose0[0]
    dy = gait[-1].pose1[1] - gait[0].pose0[1]
    # twice the friction capacity: it slides forward, by more than the friction's build-up, not sideways as far
    assert dx > 4e-3 and abs(dy) < 0.5 * dx
    # the grains hold it back, by less than the push (it slides), with a friction coefficient of the order of
    # the plate's on the grains (Coulomb: drag / normal load)
    drag = -np.mean([s.hull_force[0] for s in gait])
    normal = np.mean([s.hull_force[2] for s in gait])
    assert 0 < drag < 2.0 * mu * body.weight
    assert 0.25 * mu < drag / normal < 3.0 * mu


@pytest.mark.parametrize("argv, word", [(["--workers", "0"], "--workers = '0'"), (["--quik"], "--quik"),
                                        (["--workers"], "--workers = ''")])
def test_benchmark_refuses_bad_options(argv, word, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert word in err and len(err.splitlines()) == 1
