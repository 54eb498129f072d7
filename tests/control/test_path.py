import math

import numpy as np
import pytest

from control.path import Arc, Path, PathParams, desired_heading, heading_torque, path_control


def test_line_projection_hand_cases():
    p = Path.polyline([(0.0, 0.0), (4.0, 0.0), (4.0, 4.0)])
    pr = p.project(2.0, -1.5)  # right of the first leg
    assert (pr.s_m, pr.e_ct_m, pr.heading_rad) == pytest.approx((2.0, -1.5, 0.0))
    pr = p.project(3.0, 2.0)  # left of the 2nd leg (heading +y): e_CT < 0 is right
    assert pr.s_m == pytest.approx(6.0)
    assert pr.e_ct_m == pytest.approx(1.0)  # x=3 is left of a +y heading line at x=4
    assert pr.heading_rad == pytest.approx(math.pi / 2)
    pr = p.project(-2.0, 1.0)  # before the start: extended tangent
    assert (pr.s_m, pr.e_ct_m) == pytest.approx((-2.0, 1.0))
    pr = p.project(4.0, 7.0)  # past the end
    assert (pr.s_m, pr.e_ct_m) == pytest.approx((11.0, 0.0))


def test_arc_projection_hand_cases():
    # quarter circle, centre (0, 0), radius 2, from angle -pi/2 CCW: starts at (0, -2) heading +x
    arc = Path([Arc(0.0, 0.0, 2.0, -math.pi / 2, math.pi / 2)])
    pr = arc.project(math.sqrt(2) * 1.5, -math.sqrt(2) * 1.5)  # radius 3 at -45 deg: outside
    assert pr.s_m == pytest.approx(2.0 * math.pi / 4)
    assert pr.e_ct_m == pytest.approx(-1.0)  # outside a left turn is right of the path
    assert pr.heading_rad == pytest.approx(math.pi / 4)
    pr = arc.project(0.5, -0.5 * math.sqrt(3))  # radius 1 at -60 deg: inside (left)
    assert pr.e_ct_m == pytest.approx(1.0)
    # right-turning arc
    arc_r = Path([Arc(0.0, 0.0, 2.0, math.pi / 2, -math.pi / 2)])
    pr = arc_r.project(0.0, 3.0)  # start (0, 2) heading +x: outside of a right turn is left
    assert pr.e_ct_m == pytest.approx(1.0)
    assert pr.heading_rad == pytest.approx(0.0)


def test_chain_is_g1_continuous_and_lengths_add():
    p = Path.chain(0.0, 0.0, 0.0, [("line", 2.0, 0.0), ("arc", 1.0, math.pi / 2), ("line", 1.0, 0.0)])
    assert p.length_m == pytest.approx(3.0 + math.pi / 2)
    end = p.project(3.0, 3.0)
    assert end.heading_rad == pytest.approx(math.pi / 2)
    assert end.e_ct_m == pytest.approx(0.0, abs=1e-12)


def test_saturation_of_eq2_and_wrapping():
    assert desired_heading(0.0, 100.0, 1.0) == pytest.approx(-math.pi / 2)
    assert desired_heading(0.0, -100.0, 1.0) == pytest.approx(math.pi / 2)
    assert desired_heading(0.0, 0.3, 2.0) == pytest.approx(-0.6)
    # theta_P near pi: theta_D wraps across +-pi
    assert desired_heading(3.0, -0.5, 1.0) == pytest.approx(3.5 - 2 * math.pi)
    # heading error across the cut goes the short way
    assert heading_torque(math.pi - 0.05, -math.pi + 0.05, 10.0) == pytest.approx(-1.0)


def test_path_control_end_of_path_stops_pushing():
    p = Path.polyline([(0.0, 0.0), (5.0, 0.0)])
    out = path_control(p, 5.0, 0.1, 0.0, PathParams())
    assert out.done and np.all(out.tau == 0.0)
    out = path_control(p, 1.0, 0.1, 0.0, PathParams(f_obj_n=42.0))
    assert not out.done and out.tau[0] == 42.0 and out.progress_m == pytest.approx(1.0)


def test_bad_paths_are_refused():
    with pytest.raises(ValueError):
        Path([])
    with pytest.raises(ValueError, match="unknown segment kind"):
        Path.chain(0, 0, 0, [("spiral", 1.0, 0.0)])


def test_point_at_lies_on_the_path_at_that_arc_length():
    p = Path.chain(1.0, -1.0, 0.3, [("line", 2.0, 0.0), ("arc", 3.0, -1.0), ("line", 1.0, 0.0)])
    for s in np.linspace(0.0, p.length_m, 37):
        pr = p.project(*p.point_at(s))
        assert pr.s_m == pytest.approx(s, abs=1e-9) and pr.e_ct_m == pytest.approx(0.0, abs=1e-9)
