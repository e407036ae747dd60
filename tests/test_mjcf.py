"""MJCF robots (taskstack.mjcf): MuJoCo compiles the file, every backend reads its compiled model as
a URDF. Dynamics against MuJoCo's own model of the MJCF, the parity check on every simulator, the
same closed loop everywhere, collision geometry, defaults, and refusals."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from taskstack import robots
from taskstack.check import check_robot
from taskstack.collision import Capsule, ConvexHull, robot_geometry
from taskstack.errors import TaskError
from taskstack.plugins import registry

MESH = robots.load("panda").srdf_path.parents[1] / "meshes" / "collision" / "link4.stl"

#: An arm written the ways MJCF allows: degrees, defaults and classes, Euler sequences, a joint
#: ref and pos, inertia from geoms (densities) and an explicit full inertia, a mesh, a capsule,
#: an unlimited hinge, a slide, a site, a keyframe, armature and damping, motors with ranges.
ARM = """
<mujoco model="lab_arm">
  <compiler angle="degree" eulerseq="zyx" meshdir="{meshdir}"/>
  <asset><mesh name="forearm" file="{mesh}" scale="0.8 0.8 0.8"/></asset>
  <default>
    <joint armature="0.05" damping="0.3"/>
    <default class="big"><geom density="1200"/></default>
  </default>
  <worldbody>
    <body name="base" pos="0 0 0.05">
      <geom type="cylinder" size="0.06 0.05" density="800"/>
      <body name="shoulder" pos="0 0 0.08" euler="10 0 0">
        <joint name="pan" axis="0 0 1" range="-170 170"/>
        <geom class="big" type="capsule" fromto="0 0 0 0 0 0.25" size="0.04"/>
        <body name="upper" pos="0 0 0.25" euler="0 20 5">
          <joint name="lift" axis="0 1 0" range="-100 100" ref="15" pos="0 0 0.01"/>
          <geom type="box" size="0.03 0.03 0.12" pos="0 0 0.12"/>
          <body name="fore" pos="0 0 0.25">
            <joint name="elbow" axis="0 1 0" range="-150 150"/>
            <inertial pos="0.01 0 0.1" mass="0.9" fullinertia="0.004 0.0038 0.0011 1e-4 -5e-5 2e-5"/>
            <geom type="mesh" mesh="forearm" contype="1" conaffinity="1" mass="0"/>
            <body name="wrist" pos="0 0 0.22">
              <joint name="roll" axis="0 0 1"/>
              <geom type="sphere" size="0.035"/>
              <body name="slider" pos="0 0 0.04">
                <joint name="extend" type="slide" axis="0 0 1" range="0 0.05"/>
                <geom type="box" size="0.02 0.02 0.02" mass="0.2"/>
                <site name="attachment_site" pos="0 0 0.03"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="pan" gear="50" ctrlrange="-1 1"/>
    <motor joint="lift" forcerange="-40 40" gear="2" forcelimited="true"/>
  </actuator>
  <keyframe><key name="home" qpos="0.2 0.4 1.1 0 0.01"/></keyframe>
</mujoco>
"""


@pytest.fixture
def arm(tmp_path: Path) -> Path:
    path = tmp_path / "lab_arm.xml"
    path.write_text(ARM.format(meshdir=MESH.parent, mesh=MESH.name), encoding="utf-8")
    return path


def _mujoco_reference(path: Path):
    """MuJoCo's own model of the MJCF, with the normalisation taskstack applies."""
    model = mujoco.MjSpec.from_file(str(path)).compile()
    model.dof_armature[:] = 0.0
    model.dof_damping[:] = 0.0
    return model, mujoco.MjData(model)


def test_the_description(arm):
    description = robots.load(arm)
    assert description.name == "lab_arm"
    assert description.tool_frame == "attachment_site"
    np.testing.assert_allclose(description.home_q, [0.2, 0.4, 1.1, 0.0, 0.01])
    notes = " ".join(description.notes)
    assert "armature set to 0" in notes and "damping set to 0" in notes
    assert "2 actuator(s) not used" in notes
    model = registry().dynamics.get_obj("pinocchio")(description).model
    assert model.joint_names == ("pan", "lift", "elbow", "roll", "extend")
    np.testing.assert_allclose(
        model.position_lower[[0, 1, 4]], np.radians([-170, -100, 0]) * [1, 1, 0]
    )
    assert not np.isfinite(model.position_upper[3])  # the unlimited hinge: continuous
    np.testing.assert_allclose(model.effort_limit[:2], [50.0, 80.0])  # gear × ctrl, gear × force
    assert not np.isfinite(model.effort_limit[2])


def test_dynamics_equal_mujocos_model_of_the_mjcf(arm):
    """A (mass matrix), b + g (bias) and the tool site's position from the exported URDF equal
    MuJoCo's from the MJCF itself at random states (q = MuJoCo's qpos, joint ref included)."""
    description = robots.load(arm)
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    model, data = _mujoco_reference(arm)
    tool = dynamics.model.frame_id("attachment_site")
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "attachment_site")
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-1.0, 1.0, 5) * [1, 1, 1, 3, 0.02] + [0, 0, 0, 0, 0.02]
        dq = rng.normal(size=5)
        state = dynamics.compute(q, dq, (tool,))
        data.qpos[:], data.qvel[:] = q, dq
        mujoco.mj_forward(model, data)
        mass = np.zeros((5, 5))
        mujoco.mj_fullM(model, data, mass)  # mujoco 4: (model, data, out)
        scale = np.abs(mass).max()
        np.testing.assert_allclose(state.mass_matrix, mass, atol=1e-12 * scale)
        np.testing.assert_allclose(state.bias + state.gravity, data.qfrc_bias, atol=1e-11 * scale)
        np.testing.assert_allclose(
            state.frame(tool).position_in_world, data.site_xpos[site], atol=1e-12
        )


def test_every_simulator_agrees_and_runs_the_same(arm):
    description = robots.load(arm)
    report = check_robot(description)
    assert report.passed, report.table()
    assert "  loaded: armature set to 0 (was up to 0.05)" in report.table()
    from taskstack.scenarios import run_scenario

    runs = {
        sim: run_scenario("pose_step", simulator=sim, robot=description, duration=0.6).log.q
        for sim in ("integrator", "mujoco", "pybullet")
    }
    assert np.abs(runs["integrator"] - description.home_q).max() > 1e-4
    for sim in ("mujoco", "pybullet"):
        assert np.abs(runs[sim] - runs["integrator"]).max() < 1e-8, sim


def test_collision_geometry_of_an_mjcf_arm(arm):
    """The capsule comes back exact; the mesh (scaled 0.8) as its hull, where MuJoCo puts it."""
    description = robots.load(arm)
    geometry = robot_geometry(description)
    shapes = {b.frame: b.shape for b in geometry.bodies}
    assert shapes["shoulder"] == Capsule(0.04, 0.25)
    hull = shapes["fore"]
    assert isinstance(hull, ConvexHull)
    model, data = _mujoco_reference(arm)
    q = np.array([0.3, -0.5, 0.8, 1.0, 0.02])
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    mesh, geom = (
        model.mesh("forearm"),
        model.geom(
            next(g for g in range(model.ngeom) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH)
        ),
    )
    start, count = int(mesh.vertadr[0]), int(mesh.vertnum[0])
    local = model.mesh_vert[start : start + count].astype(float)
    world_mujoco = data.geom_xpos[geom.id] + local @ data.geom_xmat[geom.id].reshape(3, 3).T
    dynamics = registry().dynamics.get_obj("pinocchio")(description)
    body = next(b for b in geometry.bodies if b.frame == "fore")
    fid = dynamics.model.frame_id("fore")
    frame = dynamics.compute(q, np.zeros(5), (fid,)).frame(fid)
    in_link = body.position_in_frame + hull.vertices @ body.rotation_in_frame.T
    world_ours = frame.position_in_world + in_link @ frame.rotation_in_world.T
    gaps = np.linalg.norm(world_ours[:, None] - world_mujoco[None], axis=2).min(axis=1)
    assert gaps.max() < 1e-6  # every hull vertex is one of MuJoCo's (float32 there)


@pytest.mark.parametrize(
    "body, problem",
    [
        ('<body name="b"><joint type="ball"/><geom size="0.1"/></body>', "ball joint"),
        ('<body name="b"><freejoint/><geom size="0.1"/></body>', "free joint"),
        (
            '<body name="b"><joint name="j1" axis="0 0 1"/><joint name="j2" axis="0 1 0"/>'
            '<geom size="0.1"/></body>',
            "2 joint",
        ),
    ],
)
def test_refusals(tmp_path, body, problem):
    path = tmp_path / "bad.xml"
    path.write_text(f"<mujoco><worldbody>{body}</worldbody></mujoco>", encoding="utf-8")
    with pytest.raises(TaskError, match=rf"body 'b' has .*{problem}"):
        robots.load(path)
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><body></mujoco>", encoding="utf-8")
    with pytest.raises(TaskError, match="MuJoCo cannot compile the MJCF file"):
        robots.load(broken)
