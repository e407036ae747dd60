"""The robot's own collision geometry (taskstack.collision.robot): bodies where Pinocchio places
them, shapes, the capsule idiom, hulls against Pinocchio's own mesh distances, SRDF and
non-adjacent pairs, pair editing, errors."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin
import pytest

from taskstack import robots
from taskstack.collision import (
    Box,
    Capsule,
    CollisionModel,
    ConvexHull,
    PairDistance,
    RobotGeometry,
    Sphere,
    robot_geometry,
)
from taskstack.collision.robot import _shape_of
from taskstack.errors import TaskError
from taskstack.plugins import registry

PANDA_DATA = robots.load("panda").srdf_path.parents[1]  # example-robot-data's panda_description


def _pinocchio(description):
    model = pin.buildModelFromUrdf(str(description.urdf_path))
    dirs = [str(p) for p in description.package_dirs]
    geometry = pin.buildGeomFromUrdf(
        model, str(description.urdf_path), pin.COLLISION, package_dirs=dirs
    )
    return model, geometry


@pytest.mark.parametrize("robot", ["arm6", "ur5", "panda"])
def test_bodies_sit_where_pinocchio_places_the_geometry(robot):
    """At random configurations every body's world pose equals Pinocchio's placement of its
    geometry object (oMg), to round-off."""
    description = robots.load(robot)
    geometry = robot_geometry(description)
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    model, pin_geometry = _pinocchio(description)
    data, pin_data = model.createData(), pin.GeometryData(pin_geometry)
    rng = np.random.default_rng(0)
    by_name = {o.name: i for i, o in enumerate(pin_geometry.geometryObjects)}
    for _ in range(3):
        q = description.home_q + rng.uniform(-0.5, 0.5, len(description.home_q))
        pin.framesForwardKinematics(model, data, q)
        pin.updateGeometryPlacements(model, data, pin_geometry, pin_data)
        ids = tuple(dynamics.model.frame_id(b.frame) for b in geometry.bodies)
        state = dynamics.compute(q, np.zeros(len(q)), tuple(sorted(set(ids))))
        for body, fid in zip(geometry.bodies, ids, strict=True):
            frame = state.frame(fid)
            expected = pin_data.oMg[by_name[body.name]]
            position = frame.position_in_world + frame.rotation_in_world @ body.position_in_frame
            rotation = frame.rotation_in_world @ body.rotation_in_frame
            np.testing.assert_allclose(position, expected.translation, atol=1e-12)
            np.testing.assert_allclose(rotation, expected.rotation, atol=1e-12)


def test_shapes_of_the_shipped_robots():
    """arm6: cylinders → capsules (noted), a sphere, a box; the UR5 and the Panda: every mesh a
    convex hull holding all its vertices, the Panda's finger pads boxes; nothing skipped."""
    arm6 = robot_geometry(robots.load("arm6"))
    kinds = [type(b.shape).__name__ for b in arm6.bodies]
    assert (
        kinds.count("Capsule") == 11
        and kinds.count("Sphere") == 1
        and kinds == [*["Capsule"] * 10, "Sphere", "Box", "Capsule"]
    )
    assert sum("cylinder enclosed by a capsule" in n for n in arm6.notes) == 11
    by_name = {b.name: b for b in arm6.bodies}
    assert by_name["link2_1"].shape == Capsule(0.05, 0.4)
    assert by_name["link5_1"].shape == Box((0.07, 0.07, 0.06))
    for robot, hulls, boxes in (("ur5", 7, 1), ("panda", 9, 8)):
        description = robots.load(robot)
        geometry = robot_geometry(description)
        shapes = [b.shape for b in geometry.bodies]
        assert sum(isinstance(s, ConvexHull) for s in shapes) == hulls
        assert sum(isinstance(s, Box) for s in shapes) == boxes
        _, pin_geometry = _pinocchio(description)
        for body, obj in zip(geometry.bodies, pin_geometry.geometryObjects, strict=True):
            if isinstance(body.shape, ConvexHull):
                vertices = np.array(obj.geometry.vertices())
                gap = vertices @ body.shape.face_normals.T + body.shape.face_offsets
                assert gap.max() < 1e-9  # every mesh vertex inside (or on) the hull
        assert not [n for n in geometry.notes if "skipped" in n]


def test_hull_distances_match_pinocchio_on_the_meshes():
    """The hull distance of every SRDF self pair of the Panda is at most the distance Pinocchio's
    computeDistances gives on the raw meshes (BVH; a hull holds its mesh), and the Panda's
    collision meshes are nearly convex: at most 0.1 mm less (measured 7 µm). Exact distances
    (smoothing 0); the smoothed ones are checked in tests/test_collision.py."""
    description = robots.load("panda")
    geometry = robot_geometry(description)
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    collision = CollisionModel(
        dynamics.model, geometry.bodies, (), geometry.self_pairs, smoothing=0.0
    )
    model, pin_geometry = _pinocchio(description)
    pin_geometry.addAllCollisionPairs()
    pin.removeCollisionPairs(model, pin_geometry, str(description.srdf_path))
    data, pin_data = model.createData(), pin.GeometryData(pin_geometry)
    names = [o.name for o in pin_geometry.geometryObjects]
    rng = np.random.default_rng(1)
    compared, worst = 0, 0.0
    for _ in range(3):
        q = description.home_q + rng.uniform(-0.5, 0.5, 7)
        pin.computeDistances(model, data, pin_geometry, pin_data, q)
        expected = {
            frozenset((names[p.first], names[p.second])): r.min_distance
            for p, r in zip(pin_geometry.collisionPairs, pin_data.distanceResults, strict=True)
        }
        state = dynamics.compute(q, np.zeros(7), collision.frames())
        for pair in collision.evaluate(state):
            assert isinstance(pair, PairDistance)
            reference = expected[frozenset(pair.name.split("~"))]
            if reference > 1e-3:
                assert reference - 1e-4 < pair.distance <= reference + 1e-9, pair.name
                compared += 1
                worst = max(worst, reference - pair.distance)
    assert compared > 100 and worst > 0.0


def test_pairs_from_the_srdf_or_every_non_adjacent_pair():
    """The Panda: 44 pairs after its SRDF (91 between different links without it, 8 + 8·... of
    them adjacent); arm6 (no SRDF): every pair of bodies on links that are not one joint apart."""
    panda = robots.load("panda")
    with_srdf = robot_geometry(panda)
    assert len(with_srdf.self_pairs) == 44 and with_srdf.pairs_from.startswith("SRDF ")
    without = robot_geometry(panda, srdf=False)
    assert without.pairs_from == "every non-adjacent pair"
    assert set(map(frozenset, with_srdf.self_pairs)) <= set(map(frozenset, without.self_pairs))
    arm6 = robots.load("arm6")
    geometry = robot_geometry(arm6)
    chain = ["base_link", "link1", "link2", "link3", "link4", "link5", "link6"]
    frame = {b.name: b.frame for b in geometry.bodies}
    expected = {
        frozenset((a.name, b.name))
        for i, a in enumerate(geometry.bodies)
        for b in geometry.bodies[i + 1 :]
        if a.frame in chain and b.frame in chain
        and abs(chain.index(a.frame) - chain.index(b.frame)) > 1
    }  # fmt: skip
    assert set(map(frozenset, geometry.self_pairs)) == expected
    assert all(frame[a] != frame[b] for a, b in geometry.self_pairs)
    assert robot_geometry(arm6, self_collision=False).self_pairs == ()


def test_editing_pairs_by_link_or_body():
    geometry = robot_geometry(robots.load("panda"))
    fewer = geometry.without_pairs([("panda_link5", "panda_leftfinger")])
    assert len(fewer.self_pairs) == 40  # the four left pads
    more = fewer.with_pairs(
        [("panda_link5_0", "panda_leftfinger_0"), ("panda_link3", "panda_hand")]
    )
    assert len(more.self_pairs) == 42
    assert ("panda_link3_0", "panda_hand_0") in more.self_pairs
    assert more.with_pairs([("panda_link3_0", "panda_hand_0")]).self_pairs == more.self_pairs
    assert geometry.without_self_pairs().self_pairs == ()
    with pytest.raises(TaskError, match=r"'panda_link9' is neither.*links: panda_link0"):
        geometry.with_pairs([("panda_link9", "panda_hand")])
    with pytest.raises(
        TaskError, match=r"link 'panda_hand'\) and .* are both moved by 'panda_joint7'"
    ):
        geometry.with_pairs([("panda_hand_0", "panda_leftfinger_0")])
    with pytest.raises(TaskError, match="a pair is two names"):
        geometry.with_pairs(["panda_hand"])


def test_the_capsule_idiom_and_links():
    """Franka's panda_collision.urdf writes each link as a cylinder with a sphere of its radius
    at each end: read as one exact capsule each (spheres absorbed, pairs kept)."""
    description = robots.load(
        PANDA_DATA / "urdf" / "panda_collision.urdf",
        fixed_joints=["panda_finger_joint1", "panda_finger_joint2"],
    )
    geometry = robot_geometry(description)
    capsules = [b for b in geometry.bodies if isinstance(b.shape, Capsule)]
    assert len(capsules) == len(geometry.bodies) == 13 and geometry.notes == ()
    link1 = next(b for b in geometry.bodies if b.frame == "panda_link1")
    assert link1.shape == Capsule(0.09, 0.283)
    only = robot_geometry(description, links=["panda_link1", "panda_link4"])
    assert {b.frame for b in only.bodies} == {"panda_link1", "panda_link4"}
    with pytest.raises(TaskError, match=r"no collision bodies on links \['hand'\]"):
        robot_geometry(description, links=["hand"])


def test_skipped_geometry_is_named():
    shape, note = _shape_of(coal.Halfspace(np.array([0.0, 0.0, 1.0]), 0.0))
    assert shape is None and "Halfspace" in note and "skipped" in note
    assert _shape_of(coal.Sphere(0.1)) == (Sphere(0.1), "")


def test_robot_geometry_records():
    geometry = robot_geometry(robots.load("arm6"))
    assert isinstance(geometry, RobotGeometry) and geometry.links[0] == "base_link"
    with pytest.raises(TaskError, match="SRDF not found"):
        robot_geometry(robots.load("arm6"), srdf="/nonexistent.srdf")


def test_meshes_as_enclosing_capsules():
    """flat="capsule": each mesh's hull and each box inside its capsule (every vertex within the
    radius of the segment, one at least on it), placed in the link frame; noted with the volume
    ratio. A box's capsule runs along its longest side."""
    description = robots.load("panda")
    hulls = robot_geometry(description)
    capsules = robot_geometry(description, flat="capsule")
    assert [b.name for b in hulls.bodies] == [b.name for b in capsules.bodies]
    checked = 0
    for hull, capsule in zip(hulls.bodies, capsules.bodies, strict=True):
        assert isinstance(capsule.shape, Capsule)
        if isinstance(hull.shape, Box):
            half = 0.5 * np.array(hull.shape.size)
            corners = half * np.array(
                [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]
            )
            assert capsule.shape.length == pytest.approx(max(hull.shape.size))
        else:
            corners = hull.shape.vertices
        in_link = hull.position_in_frame + corners @ hull.rotation_in_frame.T
        local = (in_link - capsule.position_in_frame) @ capsule.rotation_in_frame
        half = 0.5 * capsule.shape.length
        axial = np.clip(local[:, 2], -half, half)
        radial = np.linalg.norm(local - np.outer(axial, [0.0, 0.0, 1.0]), axis=1)
        assert radial.max() <= capsule.shape.radius + 1e-12
        assert radial.max() >= capsule.shape.radius - 1e-9  # tight: a vertex on the surface
        checked += 1
    assert checked == 17  # 9 hulls, 8 finger boxes
    assert sum("enclosed by a capsule" in n for n in capsules.notes) == 17
    with pytest.raises(TaskError, match="flat must be 'exact' or 'capsule'"):
        robot_geometry(description, flat="box")


def test_bad_input_is_named(tmp_path):
    """A flat mesh is skipped with a warning naming it; a malformed SRDF, or one naming links the
    robot lacks, is named; a single link name is one name."""
    from taskstack.errors import CollisionGeometryWarning

    plate = tmp_path / "plate.stl"
    plate.write_text(
        "solid p\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\n"
        "endloop\nendfacet\nfacet normal 0 0 1\nouter loop\nvertex 1 0 0\nvertex 1 1 0\n"
        "vertex 0 1 0\nendloop\nendfacet\nendsolid p\n"
    )
    urdf = tmp_path / "two.urdf"
    urdf.write_text(
        """<robot name="two">
  <link name="base"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01"
    ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><geometry><mesh filename="plate.stl"/></geometry></collision>
    <collision><origin xyz="0 0 0.3"/><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <joint name="j" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>"""
    )
    description = robots.load(urdf)
    with pytest.warns(CollisionGeometryWarning, match=r"arm_0 \(link arm\).*plane.*skipped"):
        geometry = robot_geometry(description)
    assert [b.name for b in geometry.bodies] == ["base_0", "arm_1"]
    with pytest.warns(CollisionGeometryWarning):
        only_arm = robot_geometry(description, links="arm")  # one name, not its letters
    assert [b.frame for b in only_arm.bodies] == ["arm"]
    broken = tmp_path / "two.srdf"
    broken.write_text("<robot name='two'><disable_collisions link1='base'")
    with pytest.raises(TaskError, match="cannot read the SRDF"):
        robot_geometry(description, srdf=broken)  # raised before the plate's warning
    other = tmp_path / "other.srdf"
    other.write_text(
        "<robot name='x'><disable_collisions link1='hand' link2='base' reason='Adjacent'/></robot>"
    )
    with pytest.warns(CollisionGeometryWarning, match="links the robot does not have: hand"):
        robot_geometry(description, srdf=other)
