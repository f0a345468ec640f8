"""Course geometry and circle-terrain contact (faces, convex corners, concave corners)."""

from __future__ import annotations

import math

import pytest

from sim_bridge.plant import Course, PlantParams
from sim_bridge.plant.contact import Terrain

R = 0.2


def test_paper_course_exposes_its_features_in_order() -> None:
    course = Course.paper()
    assert [f.name for f in course.features] == ["D1", "D2", "D3"]
    assert course.feature("D1").start_x_m == 45.0
    assert (course.feature("D2").start_x_m, course.feature("D2").end_x_m) == (47.0, 49.0)
    assert course.feature("D3").start_x_m == 52.0
    assert all(f.end_x_m > f.start_x_m for f in course.features)
    assert Course.flat().features == ()
    with pytest.raises(KeyError):
        Course.flat().feature("D1")


@pytest.mark.parametrize("scale", [0.5, 1.0, 1.5])
def test_heights_scale(scale: float) -> None:
    course = Course.paper(scale)
    d1 = course.feature("D1")
    assert course.height_m(d1.start_x_m + 0.5 * (d1.end_x_m - d1.start_x_m)) == pytest.approx(
        0.03 * scale
    )
    assert course.height_m(48.0) == pytest.approx(0.03 * scale)
    assert course.height_m(52.0 + 0.5 * 0.03 * scale / math.tan(math.radians(15))) == (
        pytest.approx(0.015 * scale)
    )
    assert course.height_m(30.0) == 0.0
    with pytest.raises(ValueError):
        Course.paper(0.0)


def _terrain(course: Course) -> Terrain:
    return Terrain(course, PlantParams())


def test_flat_face_contact_depth_and_normal() -> None:
    (c,) = _terrain(Course.flat()).contacts(3.0, R - 0.001)
    depth, nx, nz = c[:3]
    assert depth == pytest.approx(0.001)
    assert (nx, nz) == (0.0, 1.0)
    assert _terrain(Course.flat()).contacts(3.0, R + 0.001) == []


def test_drop_edge_is_a_convex_corner_contact() -> None:
    # given: D3's top edge at (52 + run, h); the centre beyond the drop and slightly low
    course = Course.paper()
    h = 0.03
    edge_x = 52.0 + h / math.tan(math.radians(15.0))
    cx, cz = edge_x + 0.1, h + 0.17
    # when
    contacts = _terrain(course).contacts(cx, cz)
    # then: one contact at the corner, normal from the corner to the centre
    (c,) = contacts
    dist = math.hypot(0.1, 0.17)
    assert c[0] == pytest.approx(R - dist)
    assert (c[1], c[2]) == pytest.approx((0.1 / dist, 0.17 / dist))
    # (a height-only model would see the floor 170 mm below and no contact at all)
    assert course.height_m(cx) == 0.0


def test_ramp_foot_is_two_face_contacts() -> None:
    # given: the centre pressed into the concave corner at the foot of D1
    terrain = _terrain(Course.paper())
    contacts = terrain.contacts(45.0 - 0.02, R - 0.0005)
    normals = sorted((round(c[1], 6), round(c[2], 6)) for c in contacts)
    s15, c15 = math.sin(math.radians(15.0)), math.cos(math.radians(15.0))
    assert normals == [(-round(s15, 6), round(c15, 6)), (0.0, 1.0)]


def test_depth_is_continuous_from_face_to_corner() -> None:
    # given: sweeping the centre across the top edge of the sponge entry (x = 47 m, 30 mm)
    terrain = _terrain(Course.paper())
    cz = 0.03 + R - 0.005
    depths = []
    for i in range(-50, 51):
        cs = terrain.contacts(47.0 + i * 1e-4, cz)
        assert len(cs) <= 1
        depths.append(cs[0][0] if cs else 0.0)
    # then: no jump as the contact moves from the corner to the top face
    assert max(abs(a - b) for a, b in zip(depths, depths[1:], strict=False)) < 1e-4
    assert depths[-1] == pytest.approx(0.005)


def test_named_courses_harsh_is_paper_and_identified_is_the_fit() -> None:
    import json
    from pathlib import Path

    from sim_bridge.plant.course import COURSE_NAMES, IDENTIFIED_COURSE

    assert set(COURSE_NAMES) == {"paper", "harsh", "identified", "flat"}
    harsh, paper = Course.named("harsh"), Course.named("paper")
    assert harsh.surfaces == paper.surfaces and harsh.features == paper.features
    ident = Course.named("identified")
    d3 = ident.feature("D3")
    assert ident.height_m(d3.end_x_m - 1e-9) == pytest.approx(IDENTIFIED_COURSE["d3_height_m"])
    assert ident.height_m(48.0) == pytest.approx(IDENTIFIED_COURSE["sponge_thickness_m"])
    fitted = json.loads(Path("docs/course-identified.json").read_text())["parameters"]
    for name, value in IDENTIFIED_COURSE.items():
        assert value == pytest.approx(fitted[name]["value"], rel=5e-3), name
    with pytest.raises(ValueError, match="identified"):
        Course.named("moon")


def test_foam_scales_reach_the_contact_law() -> None:
    params = PlantParams()
    plain = _terrain(Course.paper()).contacts(48.0, 0.03 + R - 0.002)
    scaled = Terrain(Course.paper(foam_stiffness_scale=2.0, foam_damping_scale=0.5),
                     params).contacts(48.0, 0.03 + R - 0.002)
    assert scaled[0][3] == pytest.approx(2.0 * plain[0][3])
    assert scaled[0][4] == pytest.approx(0.5 * plain[0][4])

