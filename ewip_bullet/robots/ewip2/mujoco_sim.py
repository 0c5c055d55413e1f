"""The two-wheeled robot in MuJoCo: the same generated URDF as :class:`~.sim.EWIP2Sim`, in a second engine.

:class:`EWIP2MuJoCoSim` has :class:`~.sim.EWIP2Sim`'s interface and state conventions: the 20-state of
``ewip_bullet/robots/ewip2/sim.py``, the inputs ``tau_l``, ``tau_r`` [N·m] and ``f_in_l``, ``f_in_r`` [N] clipped
to the actuators' limits, the same rest state and the same errors for bad input (the checks are
:mod:`.sim`'s own functions, not copies). There is no second model file: the URDF text of
:func:`.urdf.build_urdf` is loaded with ``mujoco.MjSpec``, and what a URDF cannot say is added in code:

======================  ====================================================================================
what                    setting, and why
======================  ====================================================================================
floating base           a free joint on ``body`` (MuJoCo fixes a URDF's root to the world; PyBullet loads it
                        with ``useFixedBase=False``)
ground, contacts,       the planar robot's, chosen once (:func:`ewip_bullet.robots.ewip.mujoco_sim.add_world`
step                    and its table): friction 0.6, robot geoms touching the ground only, ``condim`` 3,
                        ``solref`` 2 ms, the stiff ``solimp``, for the contacts and the leg limits; a 1 ms
                        semi-implicit Euler step. The sphere wheels need nothing else (``ewip validate
                        --robot ewip2 --engines pybullet mujoco``: every class within the bounds)
inputs                  ``tau_l``, ``tau_r`` on the wheels' dofs and ``f_in_l``, ``f_in_r`` on the legs',
                        through ``qfrc_applied``. A wheel's parent is its leg, so a force on the wheel's dof
                        already acts −tau on the leg and through it on the body (the planar robot's wheel
                        hangs from the axle, hence its explicit −tau on the pitch dof)
======================  ====================================================================================

MuJoCo's free joint holds the body's origin (its centre of mass, PyBullet's base position), its quaternion, the
origin's velocity in the world frame and the angular velocity in the body's frame; :func:`.sim.base_from_state`
and :func:`.sim.state_from_base` turn those into the 20-state and back, as for PyBullet.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..ewip.mujoco_sim import add_world
from .params import EWIP2Params
from .sim import (ACTION_NAMES, STATE_DIM, STATE_NAMES, EWIP2Sim, base_from_state, check_state, check_substeps,
                  state_from_base, wheel_centres_from_base)
from .urdf import JOINT_NAMES, build_urdf

__all__ = ["EWIP2MuJoCoSim", "build_model", "ACTION_NAMES", "STATE_DIM", "STATE_NAMES"]


def build_model(params: EWIP2Params, physics_dt: float):
    """The MuJoCo model of ``params``: the generated URDF, a free joint on the body, and the planar robot's
    ground, contacts and step."""
    import mujoco  # heavy and optional: only the MuJoCo backend needs it

    spec = mujoco.MjSpec.from_string(build_urdf(params))
    add_world(spec, params.side.gravity, params.side.ground_friction, physics_dt)
    spec.body("body").add_freejoint()
    return spec.compile()


class EWIP2MuJoCoSim:
    """A MuJoCo world holding one two-wheeled robot, free in space, on a flat friction ground
    (:class:`~.sim.EWIP2Sim`'s API).

    Args:
        params: the robot; its URDF is generated from these values.
        physics_dt: the physics step [s] (1 kHz by default, as :class:`~.sim.EWIP2Sim`).
    """

    def __init__(self, params: EWIP2Params = EWIP2Params(), physics_dt: float = 1e-3) -> None:
        import mujoco  # heavy and optional: only the MuJoCo backend needs it

        if not isinstance(params, EWIP2Params):
            raise TypeError(f"params must be an EWIP2Params, got {type(params).__name__}")
        if not (np.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        self._mj = mujoco
        self.params, self.physics_dt = params, float(physics_dt)
        self.model = build_model(params, self.physics_dt)
        self.data = mujoco.MjData(self.model)
        joints = [self.model.joint(name) for name in JOINT_NAMES]   # order: phi_l, phi_r, l_l, l_r
        self._qpos = np.array([int(j.qposadr[0]) for j in joints])
        self._qvel = np.array([int(j.dofadr[0]) for j in joints])
        free = self.model.joint(self.model.body("body").jntadr[0])
        self._free_qpos, self._free_qvel = int(free.qposadr[0]), int(free.dofadr[0])
        side = params.side
        self._limits = np.array([side.tau_max, side.tau_max, side.f_in_max, side.f_in_max])  # for clip_action
        self._mirror = None
        self._closed = False
        self.time = 0.0
        self.reset(self.rest_state())

    # ------------------------------------------------------------------ state
    rest_state = EWIP2Sim.rest_state     # reads only self.params, and clip_action only self._limits: one definition
    clip_action = EWIP2Sim.clip_action

    def reset(self, state: Sequence[float]) -> np.ndarray:
        """Set the 20-state exactly and zero the clock; returns the state read back (ψ wrapped to (−π, π])."""
        self._require_open()
        state = check_state(state, self.params)
        position, rot, v_base, omega, joints = base_from_state(state)
        quaternion = np.zeros(4)
        self._mj.mju_mat2Quat(quaternion, rot.ravel())
        d, a, v = self.data, self._free_qpos, self._free_qvel
        self._mj.mj_resetData(self.model, d)
        d.qpos[a:a + 3], d.qpos[a + 3:a + 7] = position, quaternion
        d.qvel[v:v + 3], d.qvel[v + 3:v + 6] = v_base, rot.T @ omega   # MuJoCo: ω in the body's frame
        joints = np.array(joints)
        d.qpos[self._qpos], d.qvel[self._qvel] = joints[:, 0], joints[:, 1]
        self._mj.mj_forward(self.model, d)
        self.time = 0.0
        return self.state()

    def _base(self):
        """The body's position, rotation matrix, origin velocity and angular velocity (world frame)."""
        d, a, v = self.data, self._free_qpos, self._free_qvel
        rot = np.zeros(9)
        self._mj.mju_quat2Mat(rot, d.qpos[a + 3:a + 7])
        rot = rot.reshape(3, 3)
        return d.qpos[a:a + 3].copy(), rot, d.qvel[v:v + 3].copy(), rot @ d.qvel[v + 3:v + 6]

    def state(self) -> np.ndarray:
        """The current 20-state (the table of ``ewip_bullet/robots/ewip2/sim.py``)."""
        self._require_open()
        position, rot, v_base, omega = self._base()
        joints = np.column_stack([self.data.qpos[self._qpos], self.data.qvel[self._qvel]])
        return state_from_base(position, rot, v_base, omega, joints.tolist())

    def wheel_centres(self) -> np.ndarray:
        """World positions [m] of the left and right wheel centres, shape (2, 3), from the current base pose and
        leg lengths (not ``data.xpos``, which ``mj_step`` leaves at the step's start)."""
        self._require_open()
        position, rot, _, _ = self._base()
        return wheel_centres_from_base(position, rot, self.data.qpos[self._qpos[2:]], self.params)

    # --------------------------------------------------------------- dynamics
    def step(self, action: Sequence[float], n_substeps: int = 1) -> None:
        """Hold ``action = (tau_l, tau_r, f_in_l, f_in_r)`` (clipped) for ``n_substeps`` physics steps."""
        self._require_open()
        check_substeps(n_substeps)
        forces = self.clip_action(action)
        d = self.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._qvel] = forces   # the dofs in ACTION_NAMES' order: wheels, then legs
        self._mj.mj_step(self.model, d, nstep=int(n_substeps))
        self.time += n_substeps * self.physics_dt

    # ------------------------------------------------------------ rendering
    def mirror(self) -> EWIP2Sim:
        """A PyBullet :class:`~.sim.EWIP2Sim` set to this state, for the project's renderer (recorded 20-states
        of either engine also go straight to :class:`~.render.ChaseRenderer`)."""
        self._require_open()
        if self._mirror is None:
            self._mirror = EWIP2Sim(self.params, physics_dt=self.physics_dt)
        s = self.state()
        side = self.params.side
        # MuJoCo's soft leg limits can overshoot the travel by a hair, which EWIP2Sim.reset refuses.
        s[8:10] = np.clip(s[8:10], side.link_length_min, side.link_length_max)
        self._mirror.reset(s)
        return self._mirror

    # -------------------------------------------------------------- lifecycle
    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("this EWIP2MuJoCoSim is closed")

    def close(self) -> None:
        """Release the mirror (idempotent); MuJoCo's model and data are freed with the object."""
        self._closed = True
        if self._mirror is not None:
            self._mirror.close()
            self._mirror = None

    def __enter__(self) -> "EWIP2MuJoCoSim":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
