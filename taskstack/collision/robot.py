"""The robot's own collision geometry, read by Pinocchio (its URDF reader and geometry model over
coal), and the self pairs to check.

    geometry = robot_geometry(robot)                  # every <collision>; SRDF pairs if any
    geometry = geometry.without_pairs([("panda_link5", "panda_hand")])   # link or body names
    CollisionAvoidance(geometry, obstacles=[table])

Each ``<collision>`` element becomes one :class:`~taskstack.collision.bodies.RobotBody` on its
link's frame, named as Pinocchio names it (``<link>_<i>``):

* sphere → Sphere, capsule → Capsule, box → Box (exact);
* a cylinder with a sphere of its radius at each end (the capsule idiom of URDF, e.g. the Franka
  ``panda_collision.urdf``) → one Capsule, exact; any other cylinder → the Capsule of its radius
  and length (it holds the cylinder, the caps overhang by the radius; noted);
* a mesh → the ConvexHull of its vertices (Pinocchio loads it, scaled; coal's qhull builds the
  hull); a mesh that is not convex is enclosed, not followed (noted);
* anything else (planes, half-spaces, cones, ellipsoids, octrees) → skipped, named in a
  CollisionGeometryWarning and in ``notes``.

Self pairs: every pair of bodies on different links that are not rigidly attached (Pinocchio's
``addAllCollisionPairs``), minus the pairs an SRDF disables (``removeCollisionPairs``) when the
robot has one, else minus the pairs of adjacent links (one joint apart), whose bodies touch at
the joint by construction.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import coal
import numpy as np
import pinocchio as pin

from taskstack.collision.bodies import RobotBody
from taskstack.collision.shapes import Box, Capsule, ConvexHull, Shape, Sphere
from taskstack.errors import CollisionGeometryWarning, TaskError, TaskstackError
from taskstack.robots import RobotDescription

#: How close a sphere's centre must be to a cylinder's end, and its radius to the cylinder's, for
#: the three to be read as one capsule, relative to the radius (URDFs round their numbers: the
#: Franka hand's spheres are 0.08 mm off its tilted cylinder's ends, 0.2 % of the radius).
CAPSULE_IDIOM_TOLERANCE = 0.01


@dataclass(frozen=True)
class RobotGeometry:
    """A robot's collision bodies and the self pairs to keep apart.

    Attributes:
        bodies: one RobotBody per collision element (see the module docstring).
        self_pairs: (body, body) names, each pair once.
        pairs_from: where the pairs come from: ``"SRDF <path>"``, ``"every non-adjacent pair"``
            or ``"none"``.
        notes: one line per element not taken exactly (enclosed or skipped).
        moved_by: for each link with bodies, the joint that moves it (links rigidly attached
            share one: their bodies' distances never change).
    """

    bodies: tuple[RobotBody, ...]
    self_pairs: tuple[tuple[str, str], ...]
    pairs_from: str
    notes: tuple[str, ...] = ()
    moved_by: Mapping[str, str] = field(default_factory=dict)

    @property
    def links(self) -> tuple[str, ...]:
        """The links (frames) that carry bodies, in body order."""
        return tuple(dict.fromkeys(b.frame for b in self.bodies))

    def with_pairs(self, pairs: Iterable[tuple[str, str]]) -> RobotGeometry:
        """Also keep these apart: each item two names, each a body or a link (every body of it).
        Pairs already present are kept once; a pair on one link is a TaskError."""
        added = list(self.self_pairs)
        seen = {frozenset(p) for p in added}
        for first, second in self._expand(pairs, "with_pairs"):
            links = self._frame_of(first), self._frame_of(second)
            joints = [self.moved_by.get(link, link) for link in links]
            if joints[0] == joints[1]:
                raise TaskError(
                    f"with_pairs: {first!r} (link {links[0]!r}) and {second!r} (link "
                    f"{links[1]!r}) are both moved by {joints[0]!r}; their distance never changes"
                )
            if frozenset((first, second)) not in seen:
                seen.add(frozenset((first, second)))
                added.append((first, second))
        return replace(self, self_pairs=tuple(added))

    def without_pairs(self, pairs: Iterable[tuple[str, str]]) -> RobotGeometry:
        """Drop these pairs: each item two names, each a body or a link (every body of it).
        Naming a pair that is not there is allowed (it may be absent by the SRDF)."""
        dropped = {frozenset(p) for p in self._expand(pairs, "without_pairs")}
        kept = tuple(p for p in self.self_pairs if frozenset(p) not in dropped)
        return replace(self, self_pairs=kept)

    def without_self_pairs(self) -> RobotGeometry:
        """The bodies alone (robot against obstacles only)."""
        return replace(self, self_pairs=(), pairs_from="none")

    def _frame_of(self, body: str) -> str:
        return next(b.frame for b in self.bodies if b.name == body)

    def _expand(self, pairs: Iterable[tuple[str, str]], where: str) -> list[tuple[str, str]]:
        """(body, body) pairs from (name, name) items, a link name standing for its bodies."""
        bodies = {b.name for b in self.bodies}
        out: list[tuple[str, str]] = []
        for item in pairs:
            if isinstance(item, str) or len(tuple(item)) != 2:
                raise TaskError(f"{where}: a pair is two names (bodies or links), got {item!r}")
            sides = []
            for name in item:
                if name in bodies:
                    sides.append([name])
                elif name in self.links:
                    sides.append([b.name for b in self.bodies if b.frame == name])
                else:
                    raise TaskError(
                        f"{where}: {name!r} is neither a collision body nor a link with bodies; "
                        f"links: {', '.join(self.links)}; bodies: {', '.join(sorted(bodies))}"
                    )
            out += [(a, b) for a in sides[0] for b in sides[1] if a != b]
        return out


def robot_geometry(
    robot: RobotDescription,
    *,
    links: Sequence[str] | None = None,
    srdf: str | os.PathLike[str] | bool | None = True,
    self_collision: bool = True,
    flat: Literal["exact", "capsule"] = "exact",
) -> RobotGeometry:
    """The collision bodies of ``robot``'s ``<collision>`` elements and its self pairs (module
    docstring).

    Args:
        robot: a RobotDescription (``taskstack.robots.load``).
        links: keep only the bodies of these links (default every link).
        srdf: True (default): the robot's ``srdf_path`` if it has one; a path: that SRDF; False or
            None: no SRDF (every non-adjacent pair).
        self_collision: False: no self pairs at all.
        flat: what the bodies with flat faces (meshes' hulls, boxes) are. ``"exact"``: as they
            are (tight; J_d jumps where a face or an edge trades places with another as the
            closest feature: docs/collision.md). ``"capsule"``: each becomes the capsule that
            encloses it along its principal axis (strictly convex, J_d continuous but where two
            capsules turn parallel; larger, noted with its volume ratio).
    """
    if flat not in ("exact", "capsule"):
        raise TaskError(f"flat must be 'exact' or 'capsule', got {flat!r}")
    path = str(robot.urdf_path)
    try:
        model = pin.buildModelFromUrdf(path)
        geometry = pin.buildGeomFromUrdf(
            model, path, pin.COLLISION, package_dirs=[str(p) for p in robot.package_dirs]
        )
    except (RuntimeError, ValueError) as exc:
        raise TaskError(f"Pinocchio cannot read the collision geometry of {path}: {exc}") from None

    bodies: dict[int, RobotBody] = {}  # by geometry-object index
    notes: list[str] = []
    merged = _capsule_idioms(model, geometry)
    for index, obj in enumerate(geometry.geometryObjects):
        if index in merged.absorbed:
            continue
        link = model.frames[obj.parentFrame].name
        name = _body_name(obj.name)
        if index in merged.capsules:
            shape: Shape | None = merged.capsules[index]
        else:
            try:
                shape, note = _shape_of(obj.geometry)
            except TaskstackError as exc:  # a flat mesh, a box with a zero side
                shape, note = None, f"{exc}; skipped"
            if note:
                notes.append(f"{obj.name} (link {link}): {note}")
        if shape is None:
            continue
        # Pinocchio places geometry in its parent *joint*'s frame; a body sits in its link's
        placement = model.frames[obj.parentFrame].placement.actInv(obj.placement)
        position, rotation = placement.translation, placement.rotation
        if flat == "capsule" and isinstance(shape, ConvexHull | Box):
            if isinstance(shape, Box):
                half = 0.5 * np.array(shape.size)
                corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
                points, volume, what = corners * half, float(np.prod(shape.size)), "box"
            else:
                points = shape.vertices
                volume, what = float(shape.coal_geometry().computeVolume()), "mesh's hull"
            capsule, centre, axes = enclosing_capsule(points)
            ratio = _capsule_volume(capsule) / volume
            notes.append(f"{obj.name} (link {link}): {what} enclosed by a capsule ({ratio:.2f}× "
                         "its volume)")  # fmt: skip
            shape, position, rotation = capsule, position + rotation @ centre, rotation @ axes
        bodies[index] = RobotBody(name, link, shape, position, rotation)

    if isinstance(links, str):
        links = [links]
    if links is not None:
        known = sorted({b.frame for b in bodies.values()})
        unknown = [name for name in links if name not in known]
        if unknown:
            raise TaskError(
                f"robot {robot.name!r}: no collision bodies on links {unknown}; links with "
                f"bodies: {', '.join(known)}"
            )
        bodies = {i: b for i, b in bodies.items() if b.frame in links}

    pairs: list[tuple[str, str]] = []
    pairs_from = "none"
    if self_collision:
        srdf_path = robot.srdf_path if srdf is True else (Path(srdf) if srdf else None)
        geometry.addAllCollisionPairs()  # pairs of bodies on different joints
        if srdf_path is not None:
            if not Path(srdf_path).is_file():
                raise TaskError(f"robot {robot.name!r}: SRDF not found at {srdf_path}")
            _check_srdf_links(Path(srdf_path), {f.name for f in model.frames}, robot.name)
            try:
                pin.removeCollisionPairs(model, geometry, str(srdf_path))
            except RuntimeError as exc:
                raise TaskError(
                    f"robot {robot.name!r}: cannot read the SRDF {srdf_path}: {exc}"
                ) from None
            pairs_from = f"SRDF {srdf_path}"
        else:
            pairs_from = "every non-adjacent pair"
        parent = model.parents
        for pair in geometry.collisionPairs:
            first, second = merged.owner(pair.first), merged.owner(pair.second)
            if first not in bodies or second not in bodies or first == second:
                continue
            j1 = geometry.geometryObjects[first].parentJoint
            j2 = geometry.geometryObjects[second].parentJoint
            if srdf_path is None and (parent[j1] == j2 or parent[j2] == j1):
                continue  # adjacent links
            names = (bodies[first].name, bodies[second].name)
            if names not in pairs and names[::-1] not in pairs:
                pairs.append(names)
    if notes:
        skipped = [n for n in notes if "skipped" in n]
        if skipped:
            warnings.warn(
                f"robot {robot.name!r}: {len(skipped)} collision element(s) did not become "
                f"bodies: {'; '.join(skipped)}",
                CollisionGeometryWarning,
                stacklevel=2,
            )
    moved_by = {
        b.frame: model.names[geometry.geometryObjects[i].parentJoint] for i, b in bodies.items()
    }
    return RobotGeometry(tuple(bodies.values()), tuple(pairs), pairs_from, tuple(notes), moved_by)


def enclosing_capsule(points: np.ndarray) -> tuple[Capsule, np.ndarray, np.ndarray]:
    """A capsule holding ``points`` (k, 3), m: along their principal axis, radius the largest
    distance from that axis, ends pulled in as far as the points allow. Returns the Capsule, its
    centre (3,) and its axes (3, 3) (z along the segment) in the points' frame."""
    centre = points.mean(axis=0)
    axis = np.linalg.svd(points - centre)[2][0]
    along = (points - centre) @ axis
    radial = np.linalg.norm(points - centre - np.outer(along, axis), axis=1)
    radius = float(radial.max())
    reach = np.sqrt(np.maximum(radius**2 - radial**2, 0.0))
    low, high = float(np.min(along + reach)), float(np.max(along - reach))
    if high - low < 1e-9:  # short and wide: a short capsule about the middle
        middle = 0.5 * (low + high)
        low, high = middle - 5e-10, middle + 5e-10
    start, end = centre + low * axis, centre + high * axis
    segment = end - start
    t = np.clip(((points - start) @ segment) / float(segment @ segment), 0.0, 1.0)
    radius = float(np.linalg.norm(points - start - np.outer(t, segment), axis=1).max()) + 1e-12
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, axis)
    x /= np.linalg.norm(x)
    axes = np.column_stack([x, np.cross(axis, x), axis])
    return Capsule(radius, float(np.linalg.norm(segment))), 0.5 * (start + end), axes


def _capsule_volume(capsule: Capsule) -> float:
    r = capsule.radius
    return np.pi * r * r * capsule.length + 4.0 / 3.0 * np.pi * r**3


def _check_srdf_links(path: Path, frames: set[str], robot: str) -> None:
    """A CollisionGeometryWarning naming the links of the SRDF's ``<disable_collisions>`` that
    the robot does not have (Pinocchio skips them silently: the pairs they meant stay checked);
    TaskError if the file is not XML."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise TaskError(f"robot {robot!r}: cannot read the SRDF {path}: {exc}") from None
    named = {
        element.get(key, "")
        for element in root.iter("disable_collisions")
        for key in ("link1", "link2")
    }
    unknown = sorted(name for name in named if name and name not in frames)
    if unknown:
        warnings.warn(
            f"robot {robot!r}: the SRDF {path.name} disables pairs of links the robot does not "
            f"have: {', '.join(unknown)} (those entries are ignored; is it this robot's SRDF?)",
            CollisionGeometryWarning,
            stacklevel=3,
        )


def _body_name(name: str) -> str:
    for c in "~:/":
        name = name.replace(c, "_")
    return name


def _shape_of(geometry: coal.CollisionGeometry) -> tuple[Shape | None, str]:
    """The taskstack shape of a coal geometry and a note when it is not exact (or skipped)."""
    if isinstance(geometry, coal.Sphere):
        return Sphere(geometry.radius), ""
    if isinstance(geometry, coal.Capsule):
        return Capsule(geometry.radius, 2.0 * geometry.halfLength), ""
    if isinstance(geometry, coal.Box):
        return Box(tuple(2.0 * np.array(geometry.halfSide))), ""
    if isinstance(geometry, coal.Cylinder):
        shape = Capsule(geometry.radius, 2.0 * geometry.halfLength)
        return shape, f"cylinder enclosed by a capsule (caps overhang by {geometry.radius:.4g} m)"
    if isinstance(geometry, coal.BVHModelBase):
        points = np.array(geometry.vertices(), dtype=float)
        hull = ConvexHull(points)
        volume = _mesh_volume(geometry)
        hull_volume = float(hull.coal_geometry().computeVolume())
        note = ""
        if volume is not None and hull_volume > 1.02 * volume:
            note = f"mesh enclosed by its convex hull ({hull_volume / volume:.2f}× its volume)"
        return hull, note
    if isinstance(geometry, coal.ConvexBase):
        return ConvexHull(np.array(geometry.points(), dtype=float)), ""
    kind = type(geometry).__name__
    return None, f"a {kind} is not a shape the distance handles, skipped"


def _mesh_volume(mesh: coal.BVHModelBase) -> float | None:
    """The volume a closed triangle mesh encloses, m³ (None if it cannot be computed)."""
    try:
        volume = float(mesh.computeVolume())
    except (RuntimeError, AttributeError):
        return None
    return volume if volume > 0.0 else None


@dataclass(frozen=True)
class _Idioms:
    """Cylinders read as capsules with the spheres they absorb (geometry-object indices)."""

    capsules: dict[int, Capsule]
    absorbed: dict[int, int]  # sphere index → the cylinder's

    def owner(self, index: int) -> int:
        return self.absorbed.get(index, index)


def _capsule_idioms(model: pin.Model, geometry: pin.GeometryModel) -> _Idioms:
    """Each cylinder with a sphere of its radius centred on each of its ends, on the same frame:
    the capsule URDF cannot write."""
    objects = list(geometry.geometryObjects)
    capsules: dict[int, Capsule] = {}
    absorbed: dict[int, int] = {}
    for i, cylinder in enumerate(objects):
        if not isinstance(cylinder.geometry, coal.Cylinder):
            continue
        radius, half = cylinder.geometry.radius, cylinder.geometry.halfLength
        axis = cylinder.placement.rotation[:, 2]
        ends = [cylinder.placement.translation + s * half * axis for s in (1.0, -1.0)]
        found = []
        for end in ends:
            match = next(
                (
                    j
                    for j, other in enumerate(objects)
                    if j not in absorbed
                    and j not in found
                    and isinstance(other.geometry, coal.Sphere)
                    and other.parentFrame == cylinder.parentFrame
                    and abs(other.geometry.radius - radius) <= CAPSULE_IDIOM_TOLERANCE * radius
                    and np.linalg.norm(other.placement.translation - end)
                    <= CAPSULE_IDIOM_TOLERANCE * radius
                ),
                None,
            )
            if match is not None:
                found.append(match)
        if len(found) == 2:
            capsules[i] = Capsule(radius, 2.0 * half)
            absorbed.update({j: i for j in found})
    return _Idioms(capsules, absorbed)
