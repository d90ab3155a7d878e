"""The simulator's fins along a prescribed path (learning.sim.prescribed): the body held, the joints
given, the fins bent by the simulator's own balance."""
import dataclasses

import numpy as np
import pytest

from learning.dem.strokes import Limb
from learning.sim.crawler import Crawler, SimConfig
from learning.sim.media import medium
from learning.sim.morphology import default_morphology
from learning.sim.prescribed import prescribed_stroke

M = default_morphology()
# the fins clamped rigid up to their rivets, as the planar body holds them (the rigid body's bending mount
# plate is tested in test_sim_mechanics.py)
POPPY = medium("poppy")


def with_modulus(factor: float):
    return dataclasses.replace(M, fin_layers=tuple((t, e * factor, nu) for t, e, nu in M.fin_layers))


def sweep(windows: int = 40, fin=-0.5, base=(0.17, -0.17)):
    """A power stroke's sweep: the fin joint held down, the base joint swinging the fin back, 1 s."""
    q = np.zeros((windows + 1, 4))
    q[:, :2] = fin
    q[:, 2:] = np.linspace(*base, windows + 1)[:, None]
    return q, np.full(windows, 1.0 / windows)


def depth_of(q) -> float:
    """The body height (cm) that puts the fins' lowest element 2 cm below the surface at q[0], by the
    DEM's own kinematics (an independent oracle of the kernel's)."""
    c = Crawler(M, POPPY, SimConfig(body="planar", servo=False))
    pts = np.column_stack([c.fin_pts / 100.0, np.zeros(len(c.fin_pts))])
    return -(float(Limb.of(M).place(pts, q[0, 0], q[0, 2])[:, 2].min() * 100.0) + 2.0)


def run(morphology, compliance=True, windows=40, medium_=POPPY):
    c = Crawler(morphology, medium_, SimConfig(body="planar", servo=False, compliance=compliance))
    q, dt = sweep(windows)
    return prescribed_stroke(c, q, dt, depth_of(q))


def test_an_infinitely_stiff_fin_is_the_rigid_fin_along_a_path():
    rigid, stiff = run(M, compliance=False), run(with_modulus(1e6))
    assert np.abs(stiff.tip).max() < 1e-7 and np.abs(rigid.force[15:25, 0]).min() > 0.05
    q, dt = sweep()
    above = prescribed_stroke(Crawler(with_modulus(1e-2), POPPY, SimConfig(body="planar", servo=False)), q, dt, 1e3)
    assert np.all(above.force == 0.0) and np.all(above.tip == 0.0)  # out of the sand: nothing
    assert np.allclose(stiff.force, rigid.force, rtol=1e-6, atol=1e-9)
    assert rigid.amplitudes.shape[2] == 0 and np.all(rigid.tip == 0.0)


def test_a_soft_fin_bends_with_its_load_by_one_over_its_stiffness():
    """Sweeping back, the sand pushes the fin forward (+x); its normal points back, so it bends along
    -normal, both fins alike; while the bending is small the load barely changes with it: half the
    modulus, twice the deflection."""
    soft, softer = run(with_modulus(1e-2)), run(with_modulus(5e-3))
    mid = slice(10, 30)
    assert np.all(soft.force[mid, 0] > 0.0) and np.all(soft.tip[mid] < 0.0)
    assert np.abs(soft.tip[:, 0] - soft.tip[:, 1]).max() < 1e-12 and np.abs(soft.force[:, 1]).max() < 1e-9
    assert 0.01 < -soft.tip[mid].min() < 0.5  # cm: small beside the 2.9 cm free length
    assert softer.tip[mid, 0] / soft.tip[mid, 0] == pytest.approx(2.0, rel=0.05)
    assert soft.residual.max() < 1e-9


def test_the_bending_follows_the_pose_not_the_windows():
    """Quasi-static: the same sweep in twice as many windows bends the fin the same at the same poses
    (once it has taken up its load: the first window, which starts it bending, moves it most)."""
    coarse, fine = run(with_modulus(1e-2), windows=40), run(with_modulus(1e-2), windows=80)
    assert fine.tip[5::2, 0] == pytest.approx(coarse.tip[2:, 0], rel=0.03, abs=1e-4)
    assert fine.force[4:, 0].reshape(-1, 2).mean(axis=1) == pytest.approx(coarse.force[2:, 0], rel=0.03, abs=1e-4)


def test_moving_ground_is_refused():
    c = Crawler(M, medium("desert"), SimConfig(body="planar", servo=False))  # heterogeneous, with memory
    q, dt = sweep()
    with pytest.raises(ValueError, match="desert must be homogeneous"):
        prescribed_stroke(c, q, dt, -3.0)
    with pytest.raises(ValueError, match=r"\(S \+ 1, 4\)"):
        prescribed_stroke(Crawler(M, POPPY, SimConfig(body="planar", servo=False)), q, dt[:-1], -3.0)
