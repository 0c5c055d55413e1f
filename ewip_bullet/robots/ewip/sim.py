"""The E-WIP in PyBullet: one robot on a friction ground, on its own physics client.

State vector (the paper's order, SI units), used everywhere in the package:

=====  ===========  ==============================================================
index  name         meaning
=====  ===========  ==============================================================
0      ``x``        wheel-centre position [m]
1      ``z``        wheel-centre height [m] (= wheel radius when on the ground)
2      ``theta``    pendulum angle from the upward vertical [rad], > 0 leaning to +x
3      ``phi``      wheel angle [rad], > 0 rolling toward +x
4      ``l``        link length, wheel centre to bob centre [m]
5–9    rates        ``x_dot, z_dot, theta_dot, phi_dot, l_dot`` [m/s, rad/s]
=====  ===========  ==============================================================

Inputs: ``tau`` [N·m], the motor torque between pendulum and wheel (+tau on the
wheel, −tau on the pendulum), and ``f_in`` [N], the force along the link
(positive extends l). Commands beyond ``params.tau_max`` / ``params.f_in_max`` are
clipped to the limit (the actuators saturate); a non-finite command raises.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
from typing import Sequence

import numpy as np
import pybullet

from .params import EWIPParams
from .task import rest_state
from .urdf import JOINT_NAMES, build_urdf

STATE_NAMES = ("x", "z", "theta", "phi", "l", "x_dot", "z_dot", "theta_dot", "phi_dot", "l_dot")
STATE_DIM = 10
ACTION_NAMES = ("tau", "f_in")

# The wheel's own friction; Bullet multiplies the two bodies' coefficients, so the
# contact's coefficient is params.ground_friction.
_WHEEL_FRICTION = 1.0


def joint_limits(params: EWIPParams) -> tuple[np.ndarray, np.ndarray]:
    """The 10-state's bounds that the URDF's joints impose: θ within ±π/2, l within the link's travel."""
    lower, upper = np.full(STATE_DIM, -np.inf), np.full(STATE_DIM, np.inf)
    lower[2], upper[2] = -np.pi / 2, np.pi / 2
    lower[4], upper[4] = params.link_length_min, params.link_length_max
    return lower, upper


def checked_state(state: Sequence[float], lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """``state`` as a float 10-vector, or a ``ValueError`` naming its shape, a non-finite entry or the
    first entry outside ``[lower, upper]`` (both engines' :meth:`reset` check with this)."""
    state = np.asarray(state, dtype=float)
    if state.shape != (STATE_DIM,):
        raise ValueError(f"state must have shape (10,), got {state.shape}")
    if not np.all(np.isfinite(state)):
        raise ValueError(f"state must be finite, got {state}")
    bad = (state < lower) | (state > upper)
    if np.any(bad):
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"state {STATE_NAMES[i]}={float(state[i])!r} is outside the joint limits "
                         f"[{lower[i]}, {upper[i]}]")
    return state


class ClientOwner:
    """The lifetime of a simulation that owns one PyBullet physics client (``self._cid``): its id while open, a
    ``RuntimeError`` naming the class once closed, an idempotent :meth:`close`, a context manager, and a close
    when collected. Both robots' sims (this module's :class:`EWIPSim`, ``robots/ewip2/sim.py``'s) share it."""

    _cid: int | None = None

    @property
    def client_id(self) -> int:
        """The PyBullet physics-client id of this simulation (pass it as ``physicsClientId``)."""
        if self._cid is None:
            raise RuntimeError(f"this {type(self).__name__} is closed")
        return self._cid

    def _require_client(self) -> "BulletClient":
        return BulletClient(self.client_id)

    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if self._cid is not None:
            cid, self._cid = self._cid, None
            pybullet.disconnect(physicsClientId=cid)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:
            pass


class EWIPSim(ClientOwner):
    """A PyBullet world holding one E-WIP on a flat friction ground.

    Args:
        params: the robot; its URDF is generated from these values.
        physics_dt: the physics step [s] (1 kHz by default).
        gui: open PyBullet's GUI instead of the headless DIRECT client (a ``RuntimeError`` on Linux without
            ``DISPLAY``: PyBullet would end the process).

    Each instance owns one physics client; call :meth:`close` or use it as a
    context manager to release it.
    """

    def __init__(self, params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3, gui: bool = False) -> None:
        if not isinstance(params, EWIPParams):
            raise TypeError(f"params must be an EWIPParams, got {type(params).__name__}")
        if not (np.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            # PyBullet's GUI client exits the whole process (no exception) when it finds no X display.
            raise RuntimeError("PyBullet's GUI (render_mode='human') needs a display and DISPLAY is not set (a "
                               "headless machine?); use render_mode='rgb_array' for frames")
        self.params = params
        self.physics_dt = float(physics_dt)
        self._cid: int | None = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not connect to PyBullet (only one GUI client may exist at a time)")
        c = BulletClient(self._cid)
        c.setGravity(0, 0, -params.gravity)
        # Position correction by split impulse keeps contact penetration from
        # feeding energy back as bounce; many solver iterations make the rolling
        # contact hold without creep.
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.physics_dt, numSubSteps=0, numSolverIterations=50,
            deterministicOverlappingPairs=1,
        )

        plane_shape = c.createCollisionShape(pybullet.GEOM_PLANE)
        self.ground_id = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane_shape)
        c.changeDynamics(self.ground_id, -1, lateralFriction=params.ground_friction,
                         restitution=0.0, rollingFriction=0.0, spinningFriction=0.0)

        # The URDF goes through a private temporary file: PyBullet loads only from paths.
        fd, path = tempfile.mkstemp(suffix=".urdf", prefix="ewip_")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(build_urdf(params))
            self.robot_id = c.loadURDF(path, useFixedBase=True, flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
        finally:
            os.unlink(path)

        names = {c.getJointInfo(self.robot_id, j)[1].decode(): j for j in range(c.getNumJoints(self.robot_id))}
        self._joint_ids = [names[n] for n in JOINT_NAMES]  # order: x, z, theta, phi, l
        self.link_ids = {c.getJointInfo(self.robot_id, j)[12].decode(): j for j in names.values()}
        self._actuated_joints = [names["wheel"], names["pitch"], names["extension"]]
        for link in [-1, *names.values()]:
            # No artificial damping and no joint-speed cap: the model has neither.
            c.changeDynamics(self.robot_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                             maxJointVelocity=1e4)
        c.changeDynamics(self.robot_id, self.link_ids["wheel"], lateralFriction=_WHEEL_FRICTION,
                         restitution=0.0, rollingFriction=0.0, spinningFriction=0.0)
        c.changeDynamics(self.robot_id, self.link_ids["bob"], lateralFriction=_WHEEL_FRICTION, restitution=0.0)
        # Joints come with velocity motors that would hold them still: switch them off.
        c.setJointMotorControlArray(self.robot_id, self._joint_ids, pybullet.VELOCITY_CONTROL,
                                    forces=[0.0] * len(self._joint_ids))

        self._lower, self._upper = joint_limits(params)
        self.time = 0.0
        self.reset(self.rest_state())

    # ------------------------------------------------------------------ state
    def rest_state(self, l: float | None = None) -> np.ndarray:
        """:func:`ewip_bullet.robots.ewip.task.rest_state` of this robot."""
        return rest_state(self.params, l)

    def reset(self, state: Sequence[float]) -> np.ndarray:
        """Set the 10-state exactly and zero the clock; returns the state read back."""
        state = checked_state(state, self._lower, self._upper)
        c = self._require_client()
        for k, j in enumerate(self._joint_ids):
            c.resetJointState(self.robot_id, j, targetValue=state[k], targetVelocity=state[k + 5])
        self.time = 0.0
        return self.state()

    def state(self) -> np.ndarray:
        """The current 10-state ``(x, z, theta, phi, l, x_dot, z_dot, theta_dot, phi_dot, l_dot)``."""
        joint_states = pybullet.getJointStates(self.robot_id, self._joint_ids, physicsClientId=self.client_id)
        out = np.empty(STATE_DIM)
        for k, (position, velocity, _, _) in enumerate(joint_states):
            out[k], out[k + 5] = position, velocity
        return out

    # --------------------------------------------------------------- dynamics
    def clip_action(self, tau: float, f_in: float) -> tuple[float, float]:
        """Check a command is finite and clip it to the actuator limits."""
        # Scalar math, not numpy: this runs on every control step of every rollout.
        tau, f_in = float(tau), float(f_in)
        if not (math.isfinite(tau) and math.isfinite(f_in)):
            raise ValueError(f"action must be finite, got tau={tau!r}, f_in={f_in!r}")
        t_max, f_max = self.params.tau_max, self.params.f_in_max
        return min(max(tau, -t_max), t_max), min(max(f_in, -f_max), f_max)

    def step(self, tau: float, f_in: float, n_substeps: int = 1) -> None:
        """Hold ``(tau, f_in)`` (clipped) for ``n_substeps`` physics steps."""
        tau, f_in = self.clip_action(tau, f_in)
        cid, robot = self.client_id, self.robot_id
        # Motor between wheel and pendulum: +tau on the wheel joint; -tau on the
        # pitch joint acts on the rod, and its reaction on the axle cancels the wheel's.
        joints = self._actuated_joints
        forces = [tau, -tau, f_in]
        control, step = pybullet.setJointMotorControlArray, pybullet.stepSimulation
        for _ in range(n_substeps):
            # Bullet clears applied joint forces after every step.
            control(robot, joints, pybullet.TORQUE_CONTROL, forces=forces, physicsClientId=cid)
            step(physicsClientId=cid)
        self.time += n_substeps * self.physics_dt

    def apply_impulse_to_bob(self, impulse_x: float, impulse_z: float = 0.0) -> None:
        """Apply an external impulse [N·s] to the bob over the next physics step (a push)."""
        if not (np.isfinite(impulse_x) and np.isfinite(impulse_z)):
            raise ValueError("impulse must be finite")
        c = self._require_client()
        pos = c.getLinkState(self.robot_id, self.link_ids["bob"])[0]
        force = [impulse_x / self.physics_dt, 0.0, impulse_z / self.physics_dt]
        c.applyExternalForce(self.robot_id, self.link_ids["bob"], force, pos, pybullet.WORLD_FRAME)


class BulletClient:
    """Calls pybullet functions with this simulation's ``physicsClientId`` bound."""

    __slots__ = ("cid",)

    def __init__(self, cid: int) -> None:
        self.cid = cid

    def __getattr__(self, name: str):
        fn = getattr(pybullet, name)
        cid = self.cid
        return lambda *args, **kwargs: fn(*args, physicsClientId=cid, **kwargs)
