"""The E-WIP in MuJoCo: the same generated URDF as :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`, in a second engine.

:class:`MuJoCoSim` has :class:`~ewip_bullet.robots.ewip.sim.EWIPSim`'s interface and state conventions (the 10-state
``x, z, theta, phi, l`` and their rates, the inputs ``tau`` [N·m] and ``f_in`` [N], clipped to the
actuator limits), so :class:`~ewip_bullet.envs.core.MuJoCoBackend` puts it behind the env's
:class:`~ewip_bullet.envs.core.Backend` as PyBullet is. There is no second model file to drift: the URDF
text of :func:`ewip_bullet.robots.ewip.urdf.build_urdf` is loaded with ``mujoco.MjSpec``, and what a URDF cannot say
is added here, in code:

======================  ====================================================================================
what                    setting, and why
======================  ====================================================================================
ground                  a plane, friction ``params.ground_friction`` (0.6): MuJoCo takes the larger of two
                        geoms' coefficients, so the robot's geoms get the same value (PyBullet multiplies
                        the ground's 0.6 by the wheel's 1.0: the same 0.6 at the contact)
contacts                robot geoms touch the ground only (``contype``/``conaffinity``), as PyBullet
                        loads the URDF without self-collision; ``condim`` 3: sliding friction, no rolling
                        or torsional friction (PyBullet's are 0)
contact softness        ``solref = (CONTACT_TIMECONST, 1)``, ``solimp = CONTACT_SOLIMP``, for the ground
                        contact and the joint limits: 2 ms, the stiffest MuJoCo allows at a 1 ms step (two
                        steps), against its default 20 ms. The default lets the wheel sink 0.1 mm and
                        bounce (ż up to 0.2 m/s under the paper policies, which then fall); this keeps z
                        within 0.02 mm of the wheel radius, as PyBullet's hard contact does, and brings
                        the θ agreement with the model (``ewip validate``) from 4.5e-3 to 1.9e-3 rad
                        (PyBullet: 1.8e-3)
step                    ``physics_dt`` (1 ms), semi-implicit Euler, PyBullet's kind of integrator;
                        ``integrator="rk4"`` agrees with the model ten times closer (θ 1.4e-4 rad) for
                        about four times the cost
inputs                  ``+tau`` on the wheel's dof and ``−tau`` on the pitch dof (the motor between them),
                        ``f_in`` on the extension, through ``qfrc_applied``; a push through
                        ``xfrc_applied`` on the bob, over one step
======================  ====================================================================================

Rendering goes through the project's renderer (:mod:`ewip_bullet.media.render`): :meth:`MuJoCoSim.mirror`
is a PyBullet world set to the MuJoCo state, so frames and videos look the same in both engines.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .params import EWIPParams
from .sim import ACTION_NAMES, EWIPSim, checked_state, joint_limits
from .urdf import JOINT_NAMES, build_urdf

__all__ = ["MuJoCoSim", "CONTACT_TIMECONST", "CONTACT_SOLIMP", "INTEGRATORS", "ACTION_NAMES", "add_world"]

#: The contact's time constant [s] (``solref[0]``): 5 physics steps at 1 kHz (see the module table).
CONTACT_TIMECONST = 0.002
#: ``solimp``: the impedance from 0.99 to 0.999 over 0.5 mm of penetration (MuJoCo's default shape, harder).
CONTACT_SOLIMP = (0.99, 0.999, 0.0005, 0.5, 2.0)
#: The integrators :class:`MuJoCoSim` takes: semi-implicit Euler (PyBullet's kind, the default) or RK4.
INTEGRATORS = ("euler", "rk4")


def add_world(spec, gravity: float, ground_friction: float, physics_dt: float) -> None:
    """Add to a ``mujoco.MjSpec`` loaded from a URDF what the URDF cannot say (the module's table): the step,
    gravity [m/s²], the ground plane and its friction, and the contact and joint-limit settings.

    Every robot of the project gets these, chosen once (the two-wheeled robot's
    :mod:`~ewip_bullet.robots.ewip2.mujoco_sim` too)."""
    import mujoco  # the optional second engine: imported only when a MuJoCo simulation is made

    spec.option.timestep = physics_dt
    spec.option.gravity = [0.0, 0.0, -gravity]
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    friction = [ground_friction, 0.0, 0.0]
    for joint in spec.joints:   # the joint limits as stiff as the contact (MuJoCo's are soft too)
        joint.solref_limit = [CONTACT_TIMECONST, 1.0]
        joint.solimp_limit = list(CONTACT_SOLIMP)
    for geom in spec.geoms:
        geom.contype, geom.conaffinity, geom.condim = 1, 0, 3
        geom.friction = friction
        geom.solref = [CONTACT_TIMECONST, 1.0]
        geom.solimp = list(CONTACT_SOLIMP)
    ground = spec.worldbody.add_geom()
    ground.name, ground.type, ground.size = "ground", mujoco.mjtGeom.mjGEOM_PLANE, [0.0, 0.0, 1.0]
    ground.contype, ground.conaffinity, ground.condim = 0, 1, 3
    ground.friction = friction
    ground.solref, ground.solimp = [CONTACT_TIMECONST, 1.0], list(CONTACT_SOLIMP)


def build_model(params: EWIPParams, physics_dt: float):
    """The MuJoCo model of ``params``: the generated URDF plus the ground, contacts and step of the table."""
    import mujoco  # as in add_world

    spec = mujoco.MjSpec.from_string(build_urdf(params))
    add_world(spec, params.gravity, params.ground_friction, physics_dt)
    return spec.compile()


class MuJoCoSim:
    """A MuJoCo world holding one E-WIP on a flat friction ground (:class:`~ewip_bullet.robots.ewip.sim.EWIPSim`'s API).

    Args:
        params: the robot; its URDF is generated from these values.
        physics_dt: the physics step [s] (1 kHz by default).
        integrator: ``"euler"`` (semi-implicit, as PyBullet) or ``"rk4"``.
    """

    def __init__(self, params: EWIPParams = EWIPParams(), physics_dt: float = 1e-3, integrator: str = "euler") -> None:
        import mujoco  # as in build_model

        if not isinstance(params, EWIPParams):
            raise TypeError(f"params must be an EWIPParams, got {type(params).__name__}")
        if not (np.isfinite(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {integrator!r}")
        self._mj = mujoco
        self.params, self.physics_dt = params, float(physics_dt)
        self.model = build_model(params, self.physics_dt)
        if integrator == "rk4":
            self.model.opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
        self.data = mujoco.MjData(self.model)
        joints = [self.model.joint(name) for name in JOINT_NAMES]   # order: x, z, theta, phi, l
        self._qpos = np.array([int(j.qposadr[0]) for j in joints])
        self._qvel = np.array([int(j.dofadr[0]) for j in joints])
        dof = dict(zip(JOINT_NAMES, self._qvel))
        self._wheel, self._pitch, self._extension = dof["wheel"], dof["pitch"], dof["extension"]
        self._bob = self.model.body("bob").id
        self._lower, self._upper = joint_limits(params)
        self._mirror = None
        self._closed = False
        self.time = 0.0
        self.reset(self.rest_state())

    # ------------------------------------------------------------------ state
    rest_state = EWIPSim.rest_state     # both read only self.params: one definition

    def reset(self, state: Sequence[float]) -> np.ndarray:
        """Set the 10-state exactly and zero the clock; returns the state read back."""
        self._require_open()
        state = checked_state(state, self._lower, self._upper)
        self._mj.mj_resetData(self.model, self.data)
        self.data.qpos[self._qpos] = state[:5]
        self.data.qvel[self._qvel] = state[5:]
        self._mj.mj_forward(self.model, self.data)
        self.time = 0.0
        return self.state()

    def state(self) -> np.ndarray:
        """The current 10-state ``(x, z, theta, phi, l, x_dot, z_dot, theta_dot, phi_dot, l_dot)``."""
        self._require_open()
        return np.concatenate([self.data.qpos[self._qpos], self.data.qvel[self._qvel]])

    # --------------------------------------------------------------- dynamics
    clip_action = EWIPSim.clip_action

    def step(self, tau: float, f_in: float, n_substeps: int = 1) -> None:
        """Hold ``(tau, f_in)`` (clipped) for ``n_substeps`` physics steps."""
        self._require_open()
        tau, f_in = self.clip_action(tau, f_in)
        d = self.data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[self._wheel], d.qfrc_applied[self._pitch], d.qfrc_applied[self._extension] = tau, -tau, f_in
        self._mj.mj_step(self.model, d, nstep=n_substeps)
        d.xfrc_applied[self._bob] = 0.0   # a push lasts one physics step, as in PyBullet
        self.time += n_substeps * self.physics_dt

    def apply_impulse_to_bob(self, impulse_x: float, impulse_z: float = 0.0) -> None:
        """Apply an external impulse [N·s] to the bob over the next physics step (a push)."""
        if not (np.isfinite(impulse_x) and np.isfinite(impulse_z)):
            raise ValueError("impulse must be finite")
        self._require_open()
        self.data.xfrc_applied[self._bob, :3] = [impulse_x / self.physics_dt, 0.0, impulse_z / self.physics_dt]

    # ------------------------------------------------------------ rendering
    def mirror(self):
        """A PyBullet :class:`~ewip_bullet.robots.ewip.sim.EWIPSim` set to this state, for the project's renderer."""
        self._require_open()
        if self._mirror is None:
            self._mirror = EWIPSim(self.params, physics_dt=self.physics_dt)
        s = self.state()
        s[2] = min(max(s[2], -np.pi / 2), np.pi / 2)   # MuJoCo's soft limits can overshoot by a hair
        s[4] = min(max(s[4], self.params.link_length_min), self.params.link_length_max)
        self._mirror.reset(s)
        return self._mirror

    # -------------------------------------------------------------- lifecycle
    def _require_open(self) -> None:
        if self._closed:
            raise RuntimeError("this MuJoCoSim is closed")

    def close(self) -> None:
        """Release the mirror (idempotent); MuJoCo's model and data are freed with the object."""
        self._closed = True
        if self._mirror is not None:
            self._mirror.close()
            self._mirror = None

    def __enter__(self) -> "MuJoCoSim":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
