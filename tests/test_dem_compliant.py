"""The compliant fin in the DEM: the fin model on a mesh, the staggered coupling on stand-in loads, path
pieces and stretches, and one tiny LIGGGHTS run end to end (a cantilever plate pushed through a few
hundred grains, rigid, infinitely stiff and soft)."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import box

from learning.dem.compliant import Coupling, FinBending, compliant_stroke, settle_stretch, stretch_bounds
from learning.dem.deck import Box
from learning.dem.geometry import Path, Pose, Slide, Turn, sheet
from learning.dem.grains import POPPY, CoarseGraining
from learning.dem.simulation import Workspace, pour
from learning.dem.strokes import Limb, StrokeSpec, joint_angles, stroke_path
from learning.sim.fin import FinModel, Layer
from learning.sim.morphology import default_morphology
from tests.conftest import require_tool

SPAN, CHORD, CLAMP = 0.05, 0.02, 0.01  # m: a rectangular strip clamped up to 1 cm of its span
BOARD = (Layer(0.5, 10000.0, 0.3),)  # D = E t^3 / 12 (1 - nu^2) = 114 N mm


def strip(layers=BOARD, modes=1, edge=0.002) -> FinBending:
    model = FinModel.build(box(0.0, -50 * CHORD, 100 * SPAN, 50 * CHORD), 100 * CLAMP, layers, modes)
    return FinBending(model, sheet(box(0.0, -CHORD / 2, SPAN, CHORD / 2), edge))


def areas(tri):
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def test_a_uniform_pressure_bends_the_strip_to_the_beam_solution_in_one_iteration():
    """A pressure q on the strip's face against its normal: the coupling's fixed point is the fin model's
    static solution, the cantilever's tip q L^4 / (8 D) (exact for the first mode)."""
    fin = strip()
    q = 200.0  # Pa
    seen = []

    def run(mesh):
        seen.append(mesh)
        return -q * areas(fin.triangles)[None, :], None

    fixed = settle_stretch(run, fin, np.zeros(1), Coupling(1e-9, 1e-9, 5))
    L, D = 100 * (SPAN - CLAMP), fin.model.D  # cm, N cm
    exact = -q * 1e-4 * L**4 / (8 * D)  # N/cm^2 -> cm
    assert fixed.converged and len(fixed.tips) == 2  # the load does not depend on the shape: one step
    assert fin.tip(fixed.a_out) == pytest.approx(exact, rel=0.02)
    assert np.array_equal(seen[0], fin.triangles)  # the first run is the unbent fin


def test_a_shape_dependent_load_converges_to_the_fin_models_static_solution():
    """A Winkler-like load that eases where the fin yields, p = q + k w: the iterates converge
    geometrically to (K + K_w) a = Q_0, K_w = k c int psi^2 ds, computed here by quadrature."""
    fin = strip()
    q, k = 200.0, 1.5e5  # Pa, Pa/m

    def run(mesh):
        w = mesh[..., 2].mean(axis=1)  # each triangle's deflection at its centroid, m
        return -(q + k * w)[None, :] * areas(fin.triangles)[None, :], None

    fixed = settle_stretch(run, fin, np.zeros(1), Coupling(1e-9, 0.0, 60))
    s = np.linspace(100 * CLAMP, 100 * SPAN, 4001)
    psi = fin.model.at(s)[0][:, 0]
    c = 100 * CHORD
    Q0 = -q * 1e-4 * c * np.trapezoid(psi, s)
    Kw = k * 1e-6 * c * np.trapezoid(psi**2, s)  # Pa/m -> N/cm^3 (per cm of chord and cm of span)
    exact = Q0 / (fin.model.K[0, 0] + Kw)
    assert fixed.converged
    assert fixed.a_out[0] == pytest.approx(exact, rel=0.02)
    changes = [abs(b - a) for a, b in fixed.tips]
    assert all(b < a for a, b in zip(changes[1:], changes[2:]))  # contracting, as a fixed-point iteration


def test_the_deflected_mesh_bends_away_from_its_load_and_keeps_the_clamp_fixed():
    fin = strip()
    a = fin.amplitudes(fin.modal_load(-100.0 * areas(fin.triangles)[None, :]))  # pushed against its normal
    bent = fin.deflected(a)
    x, dz = fin.triangles[..., 0].ravel(), (bent - fin.triangles)[..., 2].ravel()
    assert np.array_equal(bent[..., :2], fin.triangles[..., :2])  # only along the normal
    assert np.all(dz[x <= CLAMP] == 0.0)  # the mount holds it
    assert np.all(dz[x > CLAMP + 1e-9] < 0.0)  # it yields the way it is pushed
    order = np.argsort(x)
    assert np.all(np.diff(dz[order]) <= 1e-15)  # more the further out
    assert fin.tip(a) == pytest.approx(dz.min() * 100, rel=1e-9)  # the tip is where it bends most


def test_an_infinitely_stiff_or_rigid_fin_is_never_bent():
    stiff = strip(layers=(Layer(0.5, 1e15, 0.3),))
    rigid = strip(layers=(), modes=0)
    load = -100.0 * areas(stiff.triangles)[None, :]
    assert np.abs(stiff.deflected(stiff.amplitudes(stiff.modal_load(load))) - stiff.triangles).max() < 1e-12
    assert np.array_equal(rigid.deflected(rigid.amplitudes(rigid.modal_load(load))), rigid.triangles)
    assert rigid.tip(rigid.amplitudes(rigid.modal_load(load))) == 0.0


@settings(max_examples=30, derandomize=True, deadline=None)
@given(t0=st.floats(0.0, 3.0), span=st.floats(0.01, 3.0))
def test_a_piece_of_a_path_replays_its_motion(t0, span):
    path = Path((Turn((0.0, 0.01, 0.02), (0.3, -1.0, 0.2), -0.7, 1.2), Slide((0.05, 0.0, -0.02), 0.8),
                 Turn((0.01, 0.0, 0.0), (0.0, 0.0, 1.0), 0.4, 1.0)))
    t1 = min(t0 + span, path.duration)
    piece = path.piece(t0, t1)
    p0 = np.array([[0.02, 0.0, 0.01], [-0.01, 0.03, 0.0]])
    at_t0 = path.points(p0, t0)
    assert piece.duration == pytest.approx(max(t1 - t0, 0.0), abs=1e-12)
    for f in (0.0, 0.3, 1.0):
        assert np.allclose(piece.points(at_t0, f * piece.duration), path.points(p0, t0 + f * piece.duration), atol=1e-12)


def test_the_joint_angles_of_a_stroke_place_the_fin_where_its_path_does():
    """The simulator is driven by joint angles, the DEM by the path: both must put the fin in one place."""
    limb = Limb.of(default_morphology())
    fin = np.array([[0.012, -0.013, 0.0], [0.077, -0.013, 0.0], [0.077, 0.013, 0.0], [0.012, 0.013, 0.0]])
    sp = stroke_path(limb, fin, StrokeSpec(-40 * np.pi / 180, 0.2, -0.2, 0.03))
    start = limb.place(fin, *sp.start)
    for t in np.linspace(0.0, sp.path.duration, 23):
        q_fin, q_base = joint_angles(sp, sp.path, np.array([t]))[0]
        assert np.allclose(limb.place(fin, q_fin, q_base), sp.path.points(start, t), atol=1e-12)


def test_stretches_tile_the_path_in_whole_force_windows():
    bounds = stretch_bounds(1037, 40, 5)
    assert bounds[0][0] == 0 and bounds[-1][1] == 1037
    assert all(a[1] == b[0] for a, b in zip(bounds, bounds[1:]))
    assert all((e - s) == 200 for s, e in bounds[:-1]) and 0 < bounds[-1][1] - bounds[-1][0] <= 200
    with pytest.raises(ValueError, match="max_iterations"):
        Coupling(0.01, 0.1, 0)


def test_a_compliant_plate_in_a_few_hundred_grains():
    """End to end: a cantilever plate hangs span-down into ~900 grains and is pushed along its normal,
    in two stretches. An infinitely stiff plate runs exactly the rigid plate's decks (the same forces to
    the last bit); a soft one bends back against the push, each run bent as the last one's load said."""
    require_tool("liggghts")
    grain = 6.0
    with Workspace() as ws:
        bed = pour(ws, POPPY, CoarseGraining(grain), Box(-0.03, 0.03, -0.03, 0.03, 0.055))
        # fin frame: span (x) straight down, chord (y) along y, normal (z) along world +x; the tip 2 mm
        # above the surface, then 2.5 cm down and 1.5 cm along the normal
        pose = Pose(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]),
                    np.array([-0.01, 0.0, bed.state.surface + SPAN + 0.002]))
        path = Path((Slide((0.0, 0.0, -0.1), 0.25), Slide((0.1, 0.0, 0.0), 0.15)))

        def push(layers, name):
            fin = strip(layers=layers, modes=1 if layers else 0, edge=0.6 * grain * 1e-3)
            return compliant_stroke(ws, bed, fin, pose, path, 0.01, 0.2, 0.002, Coupling(0.02 * grain / 10), name=name)

        rigid, stiff = push((), "rigid"), push((Layer(0.5, 1e15, 0.3),), "stiff")
        soft = push((Layer(0.5, 1e5, 0.3),), "soft")  # K = 11 N/cm: a few tenths of a mm under the push
    assert np.array_equal(stiff.forces, rigid.forces) and np.array_equal(stiff.windows, rigid.windows)
    assert np.abs(stiff.tip).max() < 1e-9
    assert len(rigid.stretches) == 2 and all(len(s.tips) == 1 for s in rigid.stretches)
    dt = np.diff(rigid.windows, axis=1)[:, 0]
    assert np.allclose(rigid.windows[1:, 0], rigid.windows[:-1, 1])  # the stretches' windows tile the path ...
    assert dt.sum() >= path.duration - 0.0101  # ... up to the last window's part
    pushing = rigid.windows[:, 0] > 0.26
    assert rigid.forces[pushing, 0].mean() < -0.05  # the grains resist the push along +x ...
    assert soft.tip[soft.windows[:, 0] > 0.2].max() < -1e-3  # ... and the soft plate bends back (-x), > 0.01 mm
    tips = [t for s in soft.stretches for t in s.tips]
    assert tips[0][0] == 0.0 and all(b[0] == a[1] for a, b in zip(tips, tips[1:]))  # each run bent by the last load
    for s in soft.stretches + rigid.stretches:  # the triangle loads, sampled, agree with the mean force
        assert np.allclose(s.sampled_force, s.mean_force, atol=0.05 * np.abs(rigid.forces).max())
