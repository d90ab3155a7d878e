"""The Laminate algebra and the named fabrication steps."""
import math

import pytest
from shapely.geometry import LineString, Point, box

from laminate import ROUND, BufferStyle, Laminate, five_layer
from laminate.features import (Circle, flexure_hinge, holes, jig_holes, mounting_holes, plain_hinge_width,
                               release_cut, supports, web)

STACK = five_layer()


def test_stack_is_the_five_layer_laminate():
    kinds = [m.kind for m in STACK.layers]
    assert kinds == ["rigid", "adhesive", "flexible", "adhesive", "rigid"]
    assert STACK.thickness_mm == pytest.approx(2.15)
    assert STACK.bond_path(0) == (1, 2) and STACK.bond_path(4) == (3, 2) and STACK.bond_path(1) == (2,)


def test_operators_act_per_layer_and_return_new_values():
    a = Laminate.uniform(STACK, box(0, 0, 10, 10))
    b = Laminate.on(STACK, box(5, 0, 15, 10), ["rigid"])
    union, diff, inter, xor = a | b, a - b, a & b, a ^ b
    assert union.areas() == pytest.approx((150, 100, 100, 100, 150))
    assert diff.areas() == pytest.approx((50, 100, 100, 100, 50))
    assert inter.areas() == pytest.approx((50, 0, 0, 0, 50))
    assert xor.areas() == pytest.approx((100, 100, 100, 100, 100))
    assert a.areas() == pytest.approx((100,) * 5)  # unchanged


def test_dilate_and_erode_use_the_explicit_style():
    sq = Laminate.uniform(STACK, box(0, 0, 10, 10))
    round_ = sq.dilate(1.0, ROUND).areas()[0]
    mitre = sq.dilate(1.0, BufferStyle(join="mitre")).areas()[0]
    assert mitre == pytest.approx(144.0)
    assert round_ == pytest.approx(100 + 40 + math.pi, rel=1e-3)
    assert sq.erode(1.0).areas()[0] == pytest.approx(64.0)


def test_laminates_on_different_stacks_do_not_mix():
    other = five_layer(rigid_mm=2.0)
    with pytest.raises(ValueError, match="different stacks"):
        Laminate.empty(STACK) | Laminate.empty(other)


def test_flexure_hinge_removes_rigid_and_adhesive_keeps_polyester():
    cut, hinge = flexure_hinge(STACK, (0, 5), (20, 5), 1.5, 90.0, "test")
    plate = Laminate.uniform(STACK, box(0, 0, 20, 10)) - cut
    a = plate.areas()
    assert a[2] == pytest.approx(200.0)  # polyester whole
    for i in (0, 1, 3, 4):
        assert a[i] == pytest.approx(200.0 - 30.0)
        assert len(plate.layers[i].geoms) == 2  # the hinge splits the rigid panel in two
    assert hinge.strip().area == pytest.approx(30.0)


def test_plain_hinge_width_formula():
    assert plain_hinge_width(90.0, 1.0) == pytest.approx(1.0)
    assert plain_hinge_width(0.0, 1.0) == 0.0
    assert plain_hinge_width(120.0, 1.0) == pytest.approx(1.0 / math.tan(math.radians(30)))


def test_jig_holes_are_keyed_so_a_rotated_sheet_does_not_fit():
    holes_ = jig_holes(box(0, 0, 200, 100), 5.0, 7.5)
    assert len(holes_) == 5
    pts = {(c.x, c.y) for c in holes_}
    rotated = {(200 - x, 100 - y) for x, y in pts}
    mirrored = {(200 - x, y) for x, y in pts}
    assert pts != rotated and pts != mirrored
    assert all(c.d == 5.0 for c in holes_)


def test_mounting_holes_rotate_and_mirror():
    ((x, y),) = [(c.x, c.y) for c in mounting_holes(((10.0, 2.0),), 3.0, at=(1.0, 1.0), angle_deg=90.0)]
    assert (x, y) == pytest.approx((-1.0, 11.0))
    ((_, ym),) = [(c.x, c.y) for c in mounting_holes(((10.0, 2.0),), 3.0, mirror=True)]
    assert ym == -2.0


def test_holes_go_through_every_layer():
    lam = Laminate.uniform(STACK, box(0, 0, 10, 10)) - holes(STACK, (Circle(5, 5, 2),))
    for a in lam.areas():
        assert a == pytest.approx(100 - math.pi, rel=1e-3)


def test_supports_bridge_the_gap_to_the_web():
    part = box(20, 20, 60, 50)
    sheet = box(0, 0, 80, 70)
    frame = web(sheet, part, 1.5)
    bars = supports(part, frame, 1.5, 1.0)
    assert len(bars.geoms) == 4
    for bar in bars.geoms:
        assert bar.intersects(frame) and bar.intersects(part)
        assert bar.difference(part).area == pytest.approx(2.0 * 1.0, rel=0.05)


def test_release_cut_is_a_thin_ring_around_the_device():
    part = box(0, 0, 10, 10)
    ring = release_cut(part, 0.1)
    assert ring.area == pytest.approx(4 * 10 * 0.1 + math.pi * 0.01, rel=1e-2)
    assert not ring.intersects(Point(5, 5))
    assert ring.intersects(LineString([(5, 5), (5, 20)]))
