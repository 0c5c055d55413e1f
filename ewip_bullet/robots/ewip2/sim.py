"""The two-wheeled robot in PyBullet: a floating base on a friction ground, on its own physics client.

State vector (SI units). It extends the planar robot's (``ewip_bullet/robots/ewip/sim.py``) to 3D: the planar x, z, θ,
φ and l keep their meaning, per side where there are two.

=====  ===========  ==========================================================================
index  name         meaning
=====  ===========  ==========================================================================
0      ``x``        midpoint between the two wheel centres, world x [m]
1      ``y``        the same point, world y [m]
2      ``z``        the same point, height [m] (= the wheel radius with both wheels on the ground)
3      ``psi``      yaw ψ [rad]: heading of the body's forward axis from world +x, counter-clockwise
                    seen from above; read back in (−π, π]
4      ``theta``    pitch θ [rad]: the legs' lean from the upward vertical, > 0 leaning forward
                    (the planar θ); |θ| < π/2
5      ``roll``     roll [rad] about the body's forward axis, > 0 raising the left side; standing
                    on both wheels, tan(roll) = (l_l − l_r) / track_width
6, 7   ``phi_l``,   wheel angles φ [rad], left and right: θ plus the wheel joint's angle (the encoder's
       ``phi_r``    reading), > 0 rolling forward; straight and without slip, ẋ = R φ̇ as in the planar robot
8, 9   ``l_l``,     leg lengths [m], bob centre line to wheel centre, left and right, in
       ``l_r``      [link_length_min, link_length_max]
10–19  rates        the time derivatives of 0–9, in the same order (``x_dot`` … ``l_r_dot``) [m/s, rad/s]
=====  ===========  ==========================================================================

The body's orientation is ``Rz(ψ) · Ry(θ) · Rx(roll)`` (yaw, then pitch, then roll, each about the axis it
finds), so ``psi_dot``, ``theta_dot`` and ``roll_dot`` are Euler-angle rates, not the body's angular
velocity; they are undefined at |θ| = π/2 (the robot lying flat), which a state may not hold.

Inputs, in this order: ``tau_l``, ``tau_r`` [N·m], each wheel's motor torque between its wheel and the body
(+tau on the wheel, −tau on the body through its leg), and ``f_in_l``, ``f_in_r`` [N], each leg's force
(positive extends it). Each is clipped to ``side.tau_max`` / ``side.f_in_max`` (the actuators saturate); a
non-finite command raises.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from typing import Sequence

import numpy as np
import pybullet

from ..ewip.sim import ClientOwner, BulletClient
from .params import EWIP2Params
from .urdf import JOINT_NAMES, SIDES, build_urdf

STATE_NAMES = ("x", "y", "z", "psi", "theta", "roll", "phi_l", "phi_r", "l_l", "l_r")
STATE_NAMES = STATE_NAMES + tuple(f"{name}_dot" for name in STATE_NAMES)
STATE_DIM = 20
ACTION_NAMES = ("tau_l", "tau_r", "f_in_l", "f_in_r")

# The wheels' and bobs' own friction; Bullet multiplies the two bodies' coefficients, so a contact's
# coefficient is the ground's (side.ground_friction), as in the planar EWIPSim.
_ROBOT_FRICTION = 1.0


def euler_matrix(psi: float, theta: float, roll: float) -> np.ndarray:
    """The body's rotation matrix ``Rz(psi) · Ry(theta) · Rx(roll)`` (body to world)."""
    cp, sp, ct, st, cr, sr = math.cos(psi), math.sin(psi), math.cos(theta), math.sin(theta), math.cos(roll), math.sin(roll)
    return np.array([
        [cp * ct, cp * st * sr - sp * cr, cp * st * cr + sp * sr],
        [sp * ct, sp * st * sr + cp * cr, sp * st * cr - cp * sr],
        [-st, ct * sr, ct * cr],
    ])


def rest_state(params: EWIP2Params = EWIP2Params(), l_l: float | None = None, l_r: float | None = None) -> np.ndarray:
    """Upright at rest on both wheels at the origin, facing +x, with leg lengths ``l_l``, ``l_r`` (default:
    the nominal one); the roll is the one both wheels on the ground give."""
    nominal = params.side.link_length_nominal
    l_l, l_r = (nominal if l is None else float(l) for l in (l_l, l_r))
    s = np.zeros(STATE_DIM)
    s[2] = params.side.wheel_radius
    s[5] = math.atan2(l_l - l_r, params.track_width)
    s[8], s[9] = l_l, l_r
    return s


def check_state(state: Sequence[float], params: EWIP2Params) -> np.ndarray:
    """``state`` as a float array, checked to be a 20-state this robot can hold; a ``ValueError`` names what is not."""
    state = np.asarray(state, dtype=float)
    if state.shape != (STATE_DIM,):
        raise ValueError(f"state must have shape ({STATE_DIM},), got {state.shape}")
    if not np.all(np.isfinite(state)):
        bad = [STATE_NAMES[i] for i in np.flatnonzero(~np.isfinite(state))]
        raise ValueError(f"state must be finite, got non-finite {', '.join(bad)}")
    side = params.side
    bounds = (
        ("theta", -math.pi / 2, math.pi / 2, "open: the Euler rates are undefined at ±π/2"),
        ("roll", -math.pi, math.pi, "closed"),
        ("l_l", side.link_length_min, side.link_length_max, "the leg's travel"),
        ("l_r", side.link_length_min, side.link_length_max, "the leg's travel"),
    )
    for name, lo, hi, why in bounds:
        value = float(state[STATE_NAMES.index(name)])
        inside = lo < value < hi if why.startswith("open") else lo <= value <= hi
        if not inside:
            raise ValueError(f"state {name}={value!r} is outside [{lo:g}, {hi:g}] ({why})")
    return state


def check_substeps(n_substeps) -> None:
    """Refuse a step count that is not an integer >= 1."""
    if isinstance(n_substeps, bool) or not isinstance(n_substeps, (int, np.integer)) or n_substeps < 1:
        raise ValueError(f"n_substeps must be an integer >= 1, got {n_substeps!r}")


def base_from_state(state: np.ndarray):
    """The floating base and joints that hold the 20-state ``state``, in any engine.

    Returns ``(position, rot, v_base, omega, joints)``: the body's origin (its centre of mass) [m], its rotation
    matrix (body to world), the origin's velocity [m/s] and the body's angular velocity [rad/s], both in the world
    frame, and each joint's ``(q, q_dot)`` in :data:`~.urdf.JOINT_NAMES`' order (wheel angles relative to the leg).
    """
    (x, y, z, psi, theta, roll, phi_l, phi_r, l_l, l_r,
     x_d, y_d, z_d, psi_d, theta_d, roll_d, phi_l_d, phi_r_d, l_l_d, l_r_d) = state.tolist()
    rot = euler_matrix(psi, theta, roll)
    # The body's origin (its centre of mass, PyBullet's base position) sits above the wheel-centre midpoint
    # by the mean leg length along the body's z.
    to_mid = rot @ np.array([0.0, 0.0, -(l_l + l_r) / 2])
    omega = _euler_rates_to_omega(psi, theta, psi_d, theta_d, roll_d)
    v_base = np.array([x_d, y_d, z_d]) - np.cross(omega, to_mid) - rot @ np.array([0.0, 0.0, -(l_l_d + l_r_d) / 2])
    position = np.array([x, y, z]) - to_mid
    joints = ((phi_l - theta, phi_l_d - theta_d), (phi_r - theta, phi_r_d - theta_d), (l_l, l_l_d), (l_r, l_r_d))
    return position, rot, v_base, omega, joints


def state_from_base(position, rot: np.ndarray, v_base, omega, joints) -> np.ndarray:
    """The 20-state of a floating base and joints (:func:`base_from_state`'s inverse; ψ read back in (−π, π])."""
    (a_l, a_l_d), (a_r, a_r_d), (l_l, l_l_d), (l_r, l_r_d) = joints
    psi = math.atan2(rot[1, 0], rot[0, 0])
    theta = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
    roll = math.atan2(rot[2, 1], rot[2, 2])
    omega = np.array(omega)
    to_mid = rot @ np.array([0.0, 0.0, -(l_l + l_r) / 2])
    mid = np.array(position) + to_mid
    v_mid = np.array(v_base) + np.cross(omega, to_mid) + rot @ np.array([0.0, 0.0, -(l_l_d + l_r_d) / 2])
    # Euler rates from the angular velocity: in the yawed frame, ω = ψ̇ e_z + θ̇ e_y + roll̇ (cos θ, 0, −sin θ).
    cp, sp = math.cos(psi), math.sin(psi)
    w_x, w_y = cp * omega[0] + sp * omega[1], -sp * omega[0] + cp * omega[1]
    theta_d = w_y
    roll_d = w_x / math.cos(theta)
    psi_d = omega[2] + roll_d * math.sin(theta)
    return np.array([
        mid[0], mid[1], mid[2], psi, theta, roll, theta + a_l, theta + a_r, l_l, l_r,
        v_mid[0], v_mid[1], v_mid[2], psi_d, theta_d, roll_d, theta_d + a_l_d, theta_d + a_r_d, l_l_d, l_r_d,
    ])


def wheel_centres_from_base(position, rot: np.ndarray, legs, params: EWIP2Params) -> np.ndarray:
    """World positions [m] of the left and right wheel centres, shape (2, 3), of a base pose and leg lengths."""
    half = params.track_width / 2
    return np.array([np.array(position) + rot @ np.array([0.0, sign * half, -l]) for (_, sign), l in zip(SIDES, legs)])


class EWIP2Sim(ClientOwner):
    """A PyBullet world holding one two-wheeled robot, free in space, on a flat friction ground.

    Args:
        params: the robot; its URDF is generated from these values.
        physics_dt: the physics step [s] (1 kHz by default, as the planar :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`).
        gui: open PyBullet's GUI instead of the headless DIRECT client (a ``RuntimeError`` on Linux without
            ``DISPLAY``: PyBullet would end the process).

    Each instance owns one physics client; call :meth:`close` or use it as a context manager to release it.
    """

    def __init__(self, params: EWIP2Params = EWIP2Params(), physics_dt: float = 1e-3, gui: bool = False) -> None:
        if not isinstance(params, EWIP2Params):
            raise TypeError(f"params must be an EWIP2Params, got {type(params).__name__}")
        if not (np.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            raise RuntimeError("PyBullet's GUI needs a display and DISPLAY is not set (a headless machine?)")
        self.params = params
        self.physics_dt = float(physics_dt)
        side = params.side
        self._cid: int | None = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not connect to PyBullet (only one GUI client may exist at a time)")
        c = BulletClient(self._cid)
        c.setGravity(0, 0, -side.gravity)
        # The planar EWIPSim's engine settings, so that the identity with it holds step for step.
        c.setPhysicsEngineParameter(fixedTimeStep=self.physics_dt, numSubSteps=0, numSolverIterations=50,
                                    deterministicOverlappingPairs=1)

        plane_shape = c.createCollisionShape(pybullet.GEOM_PLANE)
        self.ground_id = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane_shape)
        c.changeDynamics(self.ground_id, -1, lateralFriction=side.ground_friction,
                         restitution=0.0, rollingFriction=0.0, spinningFriction=0.0)

        # The URDF goes through a private temporary file: PyBullet loads only from paths.
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="ewip2_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(build_urdf(params))
            self.robot_id = c.loadURDF(path, useFixedBase=False, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)

        names = {c.getJointInfo(self.robot_id, j)[1].decode(): j for j in range(c.getNumJoints(self.robot_id))}
        self._joint_ids = [names[n] for n in JOINT_NAMES]  # order: phi_l, phi_r, l_l, l_r
        #: PyBullet link index of each link by name (the body, the base, is -1).
        self.link_ids = {"body": -1, **{c.getJointInfo(self.robot_id, j)[12].decode(): j for j in names.values()}}
        for link in self.link_ids.values():
            # No artificial damping (PyBullet gives a base 0.04 by default) and no joint-speed cap.
            c.changeDynamics(self.robot_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             maxJointVelocity=1e4)
            # A separate call: on a link, PyBullet drops every other argument of a call that sets maxJointVelocity
            # (the wheels kept the loader's 0.5, halving the ground's friction).
            c.changeDynamics(self.robot_id, link, lateralFriction=_ROBOT_FRICTION, restitution=0.0,
                             rollingFriction=0.0, spinningFriction=0.0)
        # Joints come with velocity motors that would hold them still: switch them off.
        c.setJointMotorControlArray(self.robot_id, self._joint_ids, pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * len(self._joint_ids))
        self._limits = np.array([side.tau_max, side.tau_max, side.f_in_max, side.f_in_max])
        self.time = 0.0
        self.reset(self.rest_state())

    # ------------------------------------------------------------------ state
    def rest_state(self, l_l: float | None = None, l_r: float | None = None) -> np.ndarray:
        """:func:`rest_state` of this robot."""
        return rest_state(self.params, l_l, l_r)

    def reset(self, state: Sequence[float]) -> np.ndarray:
        """Set the 20-state exactly and zero the clock; returns the state read back (ψ wrapped to (−π, π])."""
        state = check_state(state, self.params)
        c = self._require_client()
        position, _, v_base, omega, joints = base_from_state(state)
        psi, theta, roll = state[3:6].tolist()
        orientation = c.getQuaternionFromEuler([roll, theta, psi])  # PyBullet's order is also Rz·Ry·Rx
        c.resetBasePositionAndOrientation(self.robot_id, position.tolist(), orientation)
        c.resetBaseVelocity(self.robot_id, v_base.tolist(), omega.tolist())
        for j, (q, q_d) in zip(self._joint_ids, joints):
            c.resetJointState(self.robot_id, j, targetValue=q, targetVelocity=q_d)
        self.time = 0.0
        return self.state()

    def state(self) -> np.ndarray:
        """The current 20-state (the table of this module)."""
        cid, robot = self.client_id, self.robot_id
        position, quaternion = pybullet.getBasePositionAndOrientation(robot, physicsClientId=cid)
        v_base, omega = pybullet.getBaseVelocity(robot, physicsClientId=cid)
        joints = [j[:2] for j in pybullet.getJointStates(robot, self._joint_ids, physicsClientId=cid)]
        rot = np.array(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        return state_from_base(position, rot, v_base, omega, joints)

    def wheel_centres(self) -> np.ndarray:
        """World positions [m] of the left and right wheel centres, shape (2, 3), from the current base pose
        and leg lengths (not ``getLinkState``, whose positions lag one step without forward kinematics)."""
        cid, robot = self.client_id, self.robot_id
        position, quaternion = pybullet.getBasePositionAndOrientation(robot, physicsClientId=cid)
        rot = np.array(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
        legs = [j[0] for j in pybullet.getJointStates(robot, self._joint_ids[2:], physicsClientId=cid)]
        return wheel_centres_from_base(position, rot, legs, self.params)

    # --------------------------------------------------------------- dynamics
    def clip_action(self, action: Sequence[float]) -> np.ndarray:
        """Check a command ``(tau_l, tau_r, f_in_l, f_in_r)`` is four finite numbers and clip it to the limits."""
        action = np.asarray(action, dtype=float)
        if action.shape != (4,):
            raise ValueError(f"action must be (tau_l, tau_r, f_in_l, f_in_r), shape (4,), got shape {action.shape}")
        if not np.all(np.isfinite(action)):
            bad = ", ".join(f"{ACTION_NAMES[i]}={float(action[i])!r}" for i in np.flatnonzero(~np.isfinite(action)))
            raise ValueError(f"action must be finite, got {bad}")
        return np.clip(action, -self._limits, self._limits)

    def step(self, action: Sequence[float], n_substeps: int = 1) -> None:
        """Hold ``action = (tau_l, tau_r, f_in_l, f_in_r)`` (clipped) for ``n_substeps`` physics steps."""
        check_substeps(n_substeps)
        # A wheel joint's torque acts +tau on the wheel and -tau on its leg, which the prismatic joint passes
        # to the body: the motor sits between wheel and body. Order: left wheel, right wheel, left leg, right leg.
        forces = self.clip_action(action).tolist()
        cid, robot, joints = self.client_id, self.robot_id, self._joint_ids
        control, step = pybullet.setJointMotorControlArray, pybullet.stepSimulation
        for _ in range(n_substeps):
            # Bullet clears applied joint forces after every step.
            control(robot, joints, pybullet.TORQUE_CONTROL, forces=forces, physicsClientId=cid)
            step(physicsClientId=cid)
        self.time += n_substeps * self.physics_dt

    def apply_impulse_to_body(self, impulse: float) -> None:
        """A horizontal impulse [N·s] on the body along its heading (> 0 pushes it forward), over the next
        physics step (a push; the planar robot's is on its bob)."""
        if not math.isfinite(impulse):
            raise ValueError(f"impulse must be finite, got {impulse!r}")
        c = self._require_client()
        position, quaternion = c.getBasePositionAndOrientation(self.robot_id)
        psi = pybullet.getEulerFromQuaternion(quaternion)[2]
        force = [impulse / self.physics_dt * math.cos(psi), impulse / self.physics_dt * math.sin(psi), 0.0]
        c.applyExternalForce(self.robot_id, -1, force, list(position), pybullet.WORLD_FRAME)


def _euler_rates_to_omega(psi: float, theta: float, psi_d: float, theta_d: float, roll_d: float) -> np.ndarray:
    """The body's angular velocity in the world frame from the Euler rates (the inverse of :meth:`EWIP2Sim.state`'s)."""
    # In the yawed frame: ω = ψ̇ e_z + θ̇ e_y + roll̇ · Ry(θ) e_x, with Ry(θ) e_x = (cos θ, 0, −sin θ).
    w_x, w_y, w_z = roll_d * math.cos(theta), theta_d, psi_d - roll_d * math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array([cp * w_x - sp * w_y, sp * w_x + cp * w_y, w_z])
