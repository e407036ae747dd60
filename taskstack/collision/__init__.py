"""Collision geometry for the collision-avoidance task (spec §7): robot bodies, obstacles, and the
signed distance of each pair with its Jacobian and drift. No tasks here (see
:mod:`taskstack.tasks.collision`).

    geometry = robot_geometry(robot)      # the robot's own <collision> elements, SRDF pairs
    model = CollisionModel(
        dynamics.model,
        bodies=geometry.bodies,
        obstacles=[Obstacle("table", Box((1.0, 1.0, 0.05)), position_in_world=[0.5, 0.0, -0.03])],
        self_pairs=geometry.self_pairs,
    )
    for pair in model.evaluate(dynamics.compute(q, dq, model.frames())):
        pair.name, pair.distance, pair.jacobian    # "panda_hand_0~table", m, (1, n)

One module per concept:

* :mod:`~taskstack.collision.shapes`: Sphere, Capsule, Box, ConvexHull (coal geometry, cores);
* :mod:`~taskstack.collision.bodies`: RobotBody (a shape on a robot frame), Obstacle (static);
* :mod:`~taskstack.collision.robot`: the robot's own geometry through Pinocchio's geometry model
  (meshes as convex hulls) and its self pairs (an SRDF, else every non-adjacent pair);
* :mod:`~taskstack.collision.model`: CollisionModel (pairs, every distance in one C++ call);
* :mod:`~taskstack.collision.distance`: d, J_d and the drift (the derivation); computed in
  :mod:`~taskstack.collision._kernel`.

Every length is in m, every ``*_in_world`` array in world axes, rotations map the shape's axes
to the axes named after ``_in_``.
"""

from taskstack.collision.bodies import Obstacle, RobotBody
from taskstack.collision.distance import PairDistance
from taskstack.collision.model import SMOOTHING, CollisionModel, FarPair
from taskstack.collision.robot import RobotGeometry, robot_geometry
from taskstack.collision.shapes import Box, Capsule, ConvexHull, Sphere

__all__ = [
    "SMOOTHING",
    "Box",
    "Capsule",
    "CollisionModel",
    "ConvexHull",
    "FarPair",
    "Obstacle",
    "PairDistance",
    "RobotBody",
    "RobotGeometry",
    "Sphere",
    "robot_geometry",
]
