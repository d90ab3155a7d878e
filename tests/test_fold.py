"""The 3-D fold model: the hinge fold is a rigid motion that keeps the film's length, every part is
one watertight solid, the simulator's morphology agrees with the folded geometry to 0.5 mm, and
every horn's index pin lands in its link's index hole."""
import io
import math

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shapely.geometry import Polygon, box

from chelonia.model.arm import arm_geometry
from chelonia.model.body import arm_plan, body_parts
from chelonia.design import CrawlerDesign
from chelonia.fabricate.fold_model import fold_model
from chelonia.fabricate.fold_model import folded_laminate
from chelonia.model.hinges import fold_angle_deg, hinge_fold
from chelonia.model.plan import horn_spec_of
from chelonia.model.morphology import morphology_of
from hardware.horns import build_horns
from hardware.links import link_pattern
from laminate.geometry import polygons

TOL_MM = 0.5
VARIANTS = [{}, {"arm.width_mm": "32", "hinge.width_mm": "2.2"}, {"servo.profile": "ax12a", "arm.length_mm": "110"},
            {"body.apex_upturn_deg": "50", "stack.rigid_mm": "1.4"}]


def model_of(d):
    return fold_model(d, build_horns(horn_spec_of(d)), np.asarray(morphology_of(d).fin_frame, dtype=float).T)


@pytest.fixture(scope="module", params=range(len(VARIANTS)))
def folded(request):
    d = CrawlerDesign().with_updates(VARIANTS[request.param])
    return d, model_of(d)


@settings(max_examples=25, derandomize=True, deadline=None)
@given(gap=st.floats(0.3, 4.0), angle=st.floats(-170.0, 170.0), film=st.floats(0.1, 3.0))
def test_a_fold_is_rigid_and_keeps_the_film_length(gap, angle, film):
    m = hinge_fold((0.0, 0.0), (0.0, 10.0), (5.0, 0.0), gap, film, angle)
    r = m[:3, :3]
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9) and np.linalg.det(r) == pytest.approx(1.0)
    # the moving panel's edge on the film (s = +gap/2) ends a chord of the film's arc from the fixed edge
    start, end = np.array([-gap / 2.0, 0.0, film]), m @ np.array([gap / 2.0, 0.0, film, 1.0])
    th = math.radians(abs(angle))
    chord = 2.0 * gap / th * math.sin(th / 2.0) if th > 1e-9 else gap
    assert np.linalg.norm(end[:3] - start) == pytest.approx(chord, rel=1e-9)
    # the panel leaves along the arc's end tangent, turned by the fold angle
    tangent = r @ np.array([1.0, 0.0, 0.0])
    assert tangent == pytest.approx([math.cos(math.radians(angle)), 0.0, math.sin(math.radians(angle))], abs=1e-9)


def test_flat_fold_is_the_identity():
    assert np.allclose(hinge_fold((1.0, 2.0), (3.0, 5.0), (0.0, 9.0), 1.5, 1.0, 0.0), np.eye(4))


def test_every_part_is_one_watertight_solid_in_mm(folded):
    d, model = folded
    names = {p.name for p in model.parts}
    assert {"body", "arm-left", "arm-right", "fin-left", "fin-right", "fin-mount-left", "servo-base_left",
            "servo-fin_right", "horn-base_left", "horn-fin_right"} <= names
    for p in model.parts:
        assert p.mesh.is_watertight and p.mesh.is_volume and p.mesh.body_count == 1, p.name
    body = next(p for p in model.parts if p.name == "body").mesh
    assert body.bounds[1][0] - body.bounds[0][0] == pytest.approx(
        d.body.length_mm - d.body.apex_length_mm * (1 - math.cos(math.radians(d.body.apex_upturn_deg))), abs=1.5)
    servo = next(p for p in model.parts if p.name == "servo-base_left").mesh
    assert servo.bounds[0][2] == pytest.approx(d.stack.thickness_mm)  # stands on the plate


def test_stl_files_reload_as_watertight_solids(default_files):
    files, _ = default_files
    stls = {k: v for k, v in files.items() if k.startswith("fold/")}
    assert len(stls) >= 14 and files["fold.png"][:8] == b"\x89PNG\r\n\x1a\n"
    for name, data in stls.items():
        mesh = trimesh.load(io.BytesIO(data), file_type="stl")
        assert mesh.is_watertight and mesh.is_volume, name


def test_morphology_agrees_with_the_folded_robot(folded):
    d, model = folded
    m, j = morphology_of(d), model.joints
    assert np.linalg.norm(np.asarray(m.shoulder_mm) - j.shoulder_mm) <= TOL_MM
    assert np.linalg.norm(np.asarray(m.shoulder_mm) + np.asarray(m.fin_joint_mm) - j.fin_joint_mm) <= TOL_MM
    # both fold the front wall by its hinge record (its own gap, not hinge.width_mm): the same place
    assert np.asarray(m.shoulder_mm) + np.asarray(m.fin_joint_mm) == pytest.approx(j.fin_joint_mm, abs=1e-6)
    for axis, folded_axis in ((m.base_axis, j.base_axis), (m.fin_axis, j.fin_axis)):
        assert abs(np.dot(np.asarray(axis) / np.linalg.norm(axis), folded_axis)) == pytest.approx(1.0, abs=1e-9)
    # the fin's plate lies on the fin horn: its normal along the fin servo's shaft
    normal = np.asarray(m.fin_frame, dtype=float)[2]
    assert abs(np.dot(normal, j.fin_axis)) == pytest.approx(1.0, abs=1e-9)


def test_every_index_pin_lands_in_its_index_hole(folded):
    d, model = folded
    link = link_pattern(horn_spec_of(d).servo)
    slack = (link.index_hole_mm - link.index_pin_mm) / 2.0
    axes = {"base_left": model.joints.base_axis, "fin_left": model.joints.fin_axis}
    assert set(model.pins) == set(axes)
    for joint, (pin, hole) in model.pins.items():
        off = pin - hole
        across = off - np.dot(off, axes[joint]) * axes[joint]
        assert np.linalg.norm(across) < slack, joint


def test_the_fold_model_folds_every_hinge_record_by_its_own_angle():
    """Each hinge of each part (apex, both walls, the end flap) turns the panels on its moving side by
    the record's angle, the way it says, about the record's line."""
    d = CrawlerDesign().with_updates({"body.apex_upturn_deg": "40"})
    for part in body_parts(d):
        _, moves, _ = folded_laminate(d, part, 0.0)
        assert set(moves) == {h.label for h in part.hinges}, part.name
        for h in part.hinges:
            m = moves[h.label]
            axis = np.array([*h.axis, 0.0])
            assert np.allclose(m[:3, :3] @ axis, axis)  # turned about the hinge line's direction
            left = np.array([-h.axis[1], h.axis[0], 0.0])
            turned = m[:3, :3] @ left
            angle = math.degrees(math.atan2(turned[2], np.dot(turned, left)))
            assert angle == pytest.approx(fold_angle_deg(h)), (part.name, h.label)
            assert fold_angle_deg(h) == (h.fold_deg if h.folds == "up" else -h.fold_deg)
    assert {h.label: h.fold_deg for h in body_parts(d)[0].hinges} == {"apex": 40.0}


@pytest.mark.parametrize("sets", [{}, {"arm.width_mm": "40", "arm.length_mm": "70"}, {"stack.rigid_mm": "1.5"},
                                  {"servo.profile": "sg90"}, {"hinge.width_mm": "3"}])
def test_folded_wall_tabs_pass_through_the_end_flap_slots(sets):
    """The fold model folds the arm's walls and its end flap: each wall's tab, folded with its wall,
    lies inside its slot in the folded flap (clearance all round) and stands proud of its outer face."""
    d = CrawlerDesign().with_updates(sets)
    g, plan = arm_geometry(d), arm_plan(d, "left")
    part = plan.cut(d)
    _, moves, _ = folded_laminate(d, part, 0.0)
    thick = d.stack.thickness_mm
    slots = [Polygon(r) for r in plan.outline.interiors if Polygon(r).centroid.x > g.x_end]
    assert len(slots) == 2
    to_flap = np.linalg.inv(moves["end flap"])  # the folded flap's frame back to its flat place
    for wall, sign in (("front wall", 1.0), ("rear wall", -1.0)):
        region = box(g.x_end, sign * g.flap_half_mm, g.tab_end_x + 1, sign * 100)
        (tab,) = polygons(plan.outline.intersection(region))
        x0, y0, x1, y1 = tab.bounds
        corners = np.array([(x, y, z, 1.0) for x in (x0, x1) for y in (y0, y1) for z in (0.0, thick)])
        in_flap = (to_flap @ moves[wall] @ corners.T).T[:, :3]
        section = box(in_flap[:, 0].min(), in_flap[:, 1].min(), in_flap[:, 0].max(), in_flap[:, 1].max())
        (slot,) = [s for s in slots if s.intersects(section)]
        assert slot.buffer(-0.1).contains(section), (wall, slot.bounds, section.bounds)  # clearance all round
        assert in_flap[:, 2].min() <= 0.0 and in_flap[:, 2].max() >= thick + 0.5  # through the flap and proud
