import os
import shutil
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import pinocchio
import pybullet
import pytest
import yourdfpy

from ewip_bullet import EWIPParams
from ewip_bullet.robots.ewip import urdf as planar_urdf
from ewip_bullet.cli.urdf import main
from ewip_bullet.robots.ewip.urdf import JOINT_NAMES, VIRTUAL_MASS, build_urdf

#: The repository's generated URDF (the generator's default --out is relative to the working directory).
DEFAULT_URDF_PATH = Path(__file__).resolve().parent.parent / planar_urdf.DEFAULT_URDF_PATH


def test_committed_urdf_is_in_sync_with_the_defaults():
    assert DEFAULT_URDF_PATH.read_text() == build_urdf(EWIPParams()), (
        "urdf/ewip.urdf is stale: regenerate it with `ewip urdf --out urdf/ewip.urdf`"
    )


def test_generator_command_writes_the_file(tmp_path):
    out = tmp_path / "sub" / "robot.urdf"
    main(["--out", str(out)])
    assert out.read_text() == build_urdf(EWIPParams())


def test_joints_and_limits_follow_the_params():
    p = EWIPParams(link_length_min=0.2, link_length_max=0.45, rod_length=0.45, link_length_nominal=0.3, bob_mass=0.2)
    root = ET.fromstring(build_urdf(p))
    joints = {j.get("name"): j for j in root.findall("joint")}
    assert set(JOINT_NAMES) <= set(joints)
    assert joints["wheel"].get("type") == "continuous"
    assert joints["pitch"].get("type") == "revolute"
    assert joints["extension"].get("type") == "prismatic"
    lim = joints["extension"].find("limit")
    assert float(lim.get("lower")) == 0.2 and float(lim.get("upper")) == 0.45
    bob = next(link for link in root.findall("link") if link.get("name") == "bob")
    assert float(bob.find("inertial/mass").get("value")) == 0.2
    for axis_joint in ("wheel", "pitch"):
        assert joints[axis_joint].find("axis").get("xyz") == "0 1 0"


def test_loads_in_yourdfpy_with_the_papers_masses():
    robot = yourdfpy.URDF.load(str(DEFAULT_URDF_PATH), build_scene_graph=False, load_meshes=False)
    masses = {name: link.inertial.mass for name, link in robot.link_map.items() if link.inertial is not None}
    assert masses["wheel"] == pytest.approx(0.25) and masses["bob"] == pytest.approx(0.125)
    assert set(JOINT_NAMES) <= set(robot.joint_map)
    assert robot.joint_map["extension"].limit.lower == pytest.approx(0.25)


def test_loads_in_pybullet_with_inertia_from_file():
    cid = pybullet.connect(pybullet.DIRECT)
    try:
        body = pybullet.loadURDF(str(DEFAULT_URDF_PATH), useFixedBase=True,
                                 flags=pybullet.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        names = [pybullet.getJointInfo(body, j, physicsClientId=cid)[1].decode()
                 for j in range(pybullet.getNumJoints(body, physicsClientId=cid))]
        assert sorted(names) == sorted(JOINT_NAMES)
        wheel = names.index("wheel")
        info = pybullet.getDynamicsInfo(body, wheel, physicsClientId=cid)
        assert info[0] == pytest.approx(0.25)
        assert np.allclose(info[2], [0.00064375, 0.00125, 0.00064375])
        carriage = pybullet.getDynamicsInfo(body, names.index("x_slider"), physicsClientId=cid)
        assert carriage[0] == pytest.approx(VIRTUAL_MASS)  # not PyBullet's 1 kg default
    finally:
        pybullet.disconnect(physicsClientId=cid)


def test_loads_in_mujoco():
    model = mujoco.MjModel.from_xml_path(str(DEFAULT_URDF_PATH))
    joints = [model.joint(j).name for j in range(model.njnt)]
    bodies = [model.body(b).name for b in range(model.nbody)]
    print(f"MuJoCo: nq={model.nq} nv={model.nv} nbody={model.nbody} bodies={bodies} joints={joints}")
    # One coordinate per joint; the link named "world" becomes MuJoCo's world body.
    assert model.nq == model.nv == 5 and sorted(joints) == sorted(JOINT_NAMES)
    assert model.nbody == 6 and bodies[0] == "world"
    mass = {name: float(model.body(name).mass[0]) for name in bodies}
    assert mass["wheel"] == pytest.approx(0.25) and mass["bob"] == pytest.approx(0.125)
    assert mass["x_carriage"] == mass["axle"] == pytest.approx(VIRTUAL_MASS)
    assert sum(mass.values()) == pytest.approx(EWIPParams().total_mass, abs=1e-4)


def test_loads_in_pinocchio():
    model = pinocchio.buildModelFromUrdf(str(DEFAULT_URDF_PATH))
    joints = list(model.names)[1:]  # names[0] is pinocchio's "universe"
    total = sum(inertia.mass for inertia in model.inertias)
    print(f"pinocchio: nq={model.nq} nv={model.nv} joints={joints} total mass={total:.7f} kg")
    # The continuous wheel joint is stored as (cos φ, sin φ): one more position than velocities.
    assert (model.nq, model.nv) == (6, 5)
    assert sorted(joints) == sorted(JOINT_NAMES)
    assert total == pytest.approx(EWIPParams().total_mass, abs=1e-4)


def test_check_urdf_accepts_it():
    exe = shutil.which("check_urdf")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("check_urdf is missing: .ci/run must install liburdfdom-tools")
        pytest.skip("check_urdf not installed (apt-get install liburdfdom-tools)")
    result = subprocess.run([exe, str(DEFAULT_URDF_PATH)], capture_output=True, text=True, timeout=30)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "Successfully Parsed XML" in result.stdout
