"""The paper's E-WIP tracking task as a Gymnasium environment.

## Description

An Extendable Wheeled Inverted Pendulum (a wheel, a pendulum rod on its axle, and a
bob that slides along the rod) balances upright while its wheel centre tracks a
reference trajectory in x. The default reference is the paper's hold–move–hold task
(:data:`ewip_bullet.PAPER_TRAJECTORY`): hold x = 0 for 3 s, move to x = 2 m over the
next 4 s (0.5 m/s), hold for 3 s, with z held at the wheel radius. The physics is
PyBullet (:class:`ewip_bullet.EWIPSim`, 1 kHz by default); the agent acts every
``control_dt`` (0.05 s for the paper's DDPG, 0.01 s for its PPO) and the action is
held in between.

Two registered ids, one class (``error_history`` is the only difference):

=============  ===============  ============  ============================================
id             error_history    obs size      meaning
=============  ===============  ============  ============================================
``EWIP-v0``    0                10            the paper's 10 state observations
``EWIP-EH-v0`` 6                22            the paper's eq. 28: 10 states + 6 error pairs
=============  ===============  ============  ============================================

``gymnasium.make("EWIP-v0", error_history=3)`` gives 16 observations.

## Action Space

``Box(-1, 1, (2,), float32)``, mapped linearly to the actuator limits of
:class:`~ewip_bullet.EWIPParams` (``info["action_scale"] == (tau_max, f_in_max)``).
Actions outside [-1, 1] are clipped; a NaN or infinite action raises ``ValueError``.

===  ==========================================  ====  ====  ==============================  =====
Num  Action                                      Min   Max   physical value                  Unit
===  ==========================================  ====  ====  ==============================  =====
0    wheel-motor torque (pendulum ↔ wheel)       -1    1     ``tau  = a[0] * tau_max``       N·m
1    link force along the rod (> 0 extends l)    -1    1     ``f_in = a[1] * f_in_max``      N
===  ==========================================  ====  ====  ==============================  =====

With the default parameters ``tau_max = 0.5`` N·m and ``f_in_max = 5.0`` N.

## Observation Space

``Box(-inf, inf, (10 + 2·error_history + len(reference_preview) + integral_error,), float32)``, unscaled SI
values (computed in float64, returned as float32).

=======  ========================================================  =====
Num      Observation                                               Unit
=======  ========================================================  =====
0        ``x``, wheel-centre position                              m
1        ``z``, wheel-centre height (= wheel radius on the ground) m
2        ``theta``, pendulum angle from upward vertical, > 0 to +x  rad
3        ``phi``, wheel angle, > 0 rolling toward +x               rad
4        ``l``, link length, wheel centre to bob centre            m
5        ``x_dot``                                                 m/s
6        ``z_dot``                                                 m/s
7        ``theta_dot``                                             rad/s
8        ``phi_dot``                                               rad/s
9        ``l_dot``                                                 m/s
10+2k    ``e_{k+1,x} = x_ref − x`` at ``k`` control steps ago      m
11+2k    ``e_{k+1,z} = z_ref − z`` at ``k`` control steps ago      m
=======  ========================================================  =====

The error pairs are most recent first: ``e_1`` is the error at the time of the
observation itself, ``e_2`` one control step earlier, and so on (``k = 0 …
error_history − 1``). On reset the whole history is filled with the current error.

## Rewards

Per control step, with ``a`` the normalised (clipped) action, ``e`` the tracking
error and ``(ẋ_ref, ż_ref)`` the reference velocity (:meth:`Trajectory.velocity`),
all evaluated on the state after the step:

    cost = theta_weight·θ² + theta_dot_weight·θ̇² + action_weight·(|a0| + |a1|)
         + x_error_weight·|e_x| + z_error_weight·|e_z|
         + velocity_error_weight·(|ẋ − ẋ_ref| + |ż − ż_ref|)

    reward = alive_bonus − alive_bonus·tanh(cost / alive_bonus) + precision + penalty   (saturate_cost=True)
    reward = alive_bonus − cost + precision + penalty                                   (saturate_cost=False)

Two optional terms (weight 0 by default, so the paper protocol's reward is the one above):
``cost`` also holds ``action_rate_weight·(|a0 − a0'| + |a1 − a1'|)``, the change of the action
since the previous step (zero after a reset), and ``precision = x_precision_weight·exp(−(e_x /
x_precision_scale)²)`` rewards being close to the reference.

The saturated form equals the paper's ``0.3 − cost`` for small cost but never drops
below 0, so every step survived earns ≥ 0 while a fall costs ``−fall_penalty``: with
the literal form, falling early is the better policy (see ``docs/paper-notes.md``).
``penalty`` is ``−fall_penalty`` on termination by |θ| > ``max_abs_theta``, else
``−out_of_bounds_penalty`` on termination by |x| > ``max_abs_x``, else 0.

Every term is in ``info``: ``reward_alive`` (= alive_bonus), ``cost_theta``,
``cost_theta_dot``, ``cost_action``, ``cost_x_error``, ``cost_z_error``,
``cost_velocity_error``, ``cost_action_rate``, ``cost_total`` (their sum), ``cost_saturated``
(the cost actually subtracted: ``alive_bonus·tanh(cost_total/alive_bonus)``, or ``cost_total``),
``reward_precision`` and ``reward_penalty``, so that ``reward == reward_alive − cost_saturated +
reward_precision + reward_penalty``. Also: ``tracking_error_x``, ``tracking_error_z``, ``time`` [s],
``reference`` ``(x_ref, z_ref)``, ``action_physical`` ``(tau, f_in)`` as applied,
``action_scale``, ``state`` (a float64 copy of the 10-state), ``physics_error`` and
``model_invalid``. The observation, the reward and the fall test are those of
:mod:`ewip_bullet.task`, shared with the controllers and the evaluation.

## Starting State

Drawn from ``start`` (a :class:`ewip_bullet.task.StartDistribution`, by default
:data:`ewip_bullet.task.DEFAULT_START`) with ``self.np_random``: upright at rest on the ground
at x = 0 with the nominal link length (:func:`ewip_bullet.task.rest_state`), plus uniform
perturbations θ ± 0.02 rad, θ̇ ± 0.05 rad/s, x ± 0.01 m (φ = x / R_w, rolled there), each
amplitude times ``reset_noise_scale``. ``reset(options={"state": s})`` sets the exact 10-state
``s`` instead (shape (10,), finite, within the joint limits: |θ| ≤ π/2 and l in
[link_length_min, link_length_max], the wheel not below the ground (z ≥ wheel_radius − 1 mm) and
speeds within :data:`ewip_bullet.task.MAX_SPEED`; ``ValueError`` otherwise). With ``backend="analytic"`` it must
also roll on the ground (z = R_w, ż = 0, φ̇ = ẋ / R_w: :func:`ewip_bullet.robots.ewip.analytic.check_rolling`): the no-slip
model cannot hold a slipping or airborne start, and refuses it rather than change it (PyBullet keeps it as given).

## Episode End

- **Termination**: |θ| > ``max_abs_theta`` (π/4, a fall) or |x| > ``max_abs_x`` (4 m,
  out of bounds), with the penalty above; or a blown-up simulation state (non-finite, or a speed
  beyond :data:`ewip_bullet.task.MAX_SPEED`: 50 m/s, 500 rad/s), which
  sets ``info["physics_error"] = True``, gives the reward ``−max(fall_penalty,
  out_of_bounds_penalty)``, returns the last finite observation and never raises.
  The next ``reset`` rebuilds the simulation.
- **Model invalid** (``backend="analytic"`` only): the no-slip model stopped holding (the
  friction it needs exceeds μ·N, or N ≤ 0): terminated with ``info["model_invalid"] = True``
  and the fall penalty, so that no policy learns physics that PyBullet does not have.
- **Truncation**: the trajectory ends, ``t ≥ trajectory.duration`` (10 s: 200 steps at
  ``control_dt`` 0.05, 1000 at 0.01). ``truncated`` is False when the same step
  terminates.

## Arguments

=========================  =============================  ======================================
argument                   default                        meaning
=========================  =============================  ======================================
``params``                 ``EWIPParams()``               the robot
``trajectory``             ``PAPER_TRAJECTORY``           the reference (any :class:`Trajectory`)
``control_dt``             0.05                           control period [s], a positive integer
                                                          multiple of ``physics_dt``
``physics_dt``             1e-3                           physics step [s]
``error_history``          0                              number of (e_x, e_z) pairs observed
``render_mode``            None                           None, ``"rgb_array"`` or ``"human"``
``reset_noise_scale``      1.0                            scales the start perturbations
``start``                  ``task.DEFAULT_START``         the start distribution
``reward``                 ``"default"``                  the reward: ``"default"`` (the reading above),
                                                          ``"paper"`` (eq. 30–32 as printed),
                                                          ``"quadratic"`` (the LQR's kind), a mapping
                                                          of :class:`ewip_bullet.task.Reward` fields
                                                          (``{kind: paper, x_error_weight: 1.0}``) or a
                                                          ``Reward``; its terms, weights and defaults
                                                          are declared there, once
``<any Reward field>``     (``Reward``'s)                 a shorthand: ``x_error_weight=1.0`` is
                                                          ``reward={"x_error_weight": 1.0}``
``max_abs_theta``          π/4                            fall threshold [rad]
``max_abs_x``              4.0                            bounds on x [m]
``backend``                ``"pybullet"``                 ``"pybullet"``, ``"mujoco"`` (the same URDF
                                                          in MuJoCo, :mod:`ewip_bullet.robots.ewip.mujoco_sim`)
                                                          or ``"analytic"`` (the no-slip model,
                                                          :mod:`ewip_bullet.robots.ewip.analytic`)
``relative_observation``   False                          observe ``x − x_ref`` in place of ``x``
                                                          and 0 in place of ``φ`` (not in the paper:
                                                          the dynamics depend on neither)
``reference_preview``      ``()``                         control-step offsets ``p``: append
                                                          ``x_ref(t + p·control_dt) − x`` for each
                                                          (a preview, as the MPC has; not in the
                                                          paper's eq. 28)
``integral_error``         False                          append ``Σ e_x·control_dt``, the x error's
                                                          integral since the reset [m·s] (integral
                                                          action; not in the paper)
``action_filter``          0.0                            a low-pass filter's time constant [s] on the
                                                          action (:class:`ewip_bullet.task.ActionFilter`:
                                                          the robot gets ``u += α·(a − u)``, α =
                                                          dt / (T + dt); 0 is none; not in the paper)
=========================  =============================  ======================================

With the two observation options (see :class:`ewip_bullet.task.Observation`) the observation has
``10 + 2·error_history + len(reference_preview)`` entries; :func:`ewip_bullet.controllers.load_policy`
rebuilds it from the ``env_kwargs`` an exported ``policy.json`` holds, and the ``observation_noise``
wrapper rebuilds it (with the options) from the noisy measurement.

``render_mode="rgb_array"`` returns 640×480 uint8 frames from PyBullet's TinyRenderer
(:class:`ewip_bullet.media.render.Renderer`, imported only when a frame is asked for);
``"human"`` opens PyBullet's GUI. Rendering never runs unless asked for.

## Version History

- v0: first version (PyBullet physics; the paper's eq. 28–32 as read in ``docs/paper-notes.md``).
  Later additions keep its default behaviour: ``reward="paper"``, ``start``,
  ``backend="analytic"``, ``info["model_invalid"]``, ``relative_observation``, ``reference_preview``,
  ``integral_error``, ``reward="quadratic"``, ``action_filter``.
"""

from __future__ import annotations

import dataclasses
import math
import time as _time
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet
from gymnasium import spaces

from .. import task
from ..robots.ewip.params import EWIPParams
from ..robots.ewip.sim import STATE_DIM, STATE_NAMES, EWIPSim
from ..trajectory import Trajectory
from .core import AnalyticRobot, MuJoCoBackend, PyBulletBackend, TaskCore
from .disturbances import Disturbances
from .spec import BACKENDS, EnvSpec

__all__ = ["EWIPEnv", "BACKENDS"]


class EWIPEnv(gym.Env):
    """The E-WIP tracking task (see the module docstring for spaces, reward and episode end)."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 20}

    def __init__(self, spec: EnvSpec | None = None, *, render_mode: str | None = None, **kwargs: Any) -> None:
        """``spec`` (an :class:`~ewip_bullet.envs.spec.EnvSpec`), or the keyword arguments of the table
        above that build one; ``render_mode`` is this env's own."""
        # --- validate everything before a physics client is opened ----------
        spec = EnvSpec.resolve(spec, kwargs, "EWIPEnv")
        if spec.backend == "mujoco" and render_mode == "human":
            raise ValueError("render_mode='human' is PyBullet's GUI; with backend='mujoco' use 'rgb_array' "
                             "(frames of the MuJoCo state through the project's renderer)")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        #: The env's settings (gymnasium's own ``spec`` is the registry's entry).
        self.env_spec = spec
        self.observation_builder = spec.new_observation()
        self.reward_fn = spec.reward
        self.action_filter = spec.action_low_pass

        self.params = spec.params
        self.control_dt, self.physics_dt, self.n_substeps = spec.control_dt, spec.physics_dt, spec.n_substeps
        self.error_history = spec.error_history
        self.relative_observation = spec.relative_observation
        self.reference_preview = spec.reference_preview
        self.integral_error = spec.integral_error
        self.render_mode = render_mode
        self.reset_noise_scale = spec.reset_noise_scale
        self.start = spec.start_distribution
        self.backend = spec.backend
        self.max_abs_theta, self.max_abs_x = spec.max_abs_theta, spec.max_abs_x
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / self.control_dt}

        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.obs_dim = self.observation_builder.dim
        self.observation_space = spaces.Box(-np.inf, np.inf, (self.obs_dim,), np.float32)
        self.action_scale = spec.action_scale
        # The task itself (reference, episode draws, push, physics step, reward, validity, observation)
        # is the batched core's, run here for one robot: the vector env runs the same code for N.
        definition = task.PlanarTracking(self.reward_fn, self.max_abs_theta, self.max_abs_x)
        self.core = TaskCore(None, definition=definition, trajectory=spec.trajectory, control_dt=self.control_dt,
                             n_substeps=self.n_substeps, observation=self.observation_builder,
                             action_scale=self.action_scale, action_filter=self.action_filter)
        self.core.disturbances = spec.new_disturbances()   # the spec's; wrappers add theirs

        self._sim = None
        self._renderer = None
        self._sim_broken = False
        self.last_episode = None
        self._last_render_wall = None
        self._set_sim(self._make_sim())

    # ----------------------------------------------------------------- helpers
    @property
    def disturbances(self) -> Disturbances:
        """What varies per episode (robot, reference, push, sensor noise): the wrappers set it."""
        return self.core.disturbances

    @property
    def trajectory(self) -> Trajectory:
        """The reference tracked (this episode's, under a reference sampler)."""
        return self.core.trajectories[0]

    @property
    def max_steps(self) -> int:
        """Control steps in the current reference (the episode truncates there)."""
        return self.core.max_steps

    def set_trajectory(self, trajectory: Trajectory) -> None:
        """Track ``trajectory`` from the next :meth:`reset` on."""
        if not isinstance(trajectory, Trajectory):
            raise TypeError(f"trajectory must be a Trajectory, got {type(trajectory).__name__}")
        self.core.set_reference(0, trajectory)

    def set_params(self, params: EWIPParams) -> None:
        """Simulate ``params`` from the next :meth:`reset` on; the simulation is rebuilt when they change
        (the robot randomization wrapper uses this). The action scale stays that of the nominal robot."""
        if not isinstance(params, EWIPParams):
            raise TypeError(f"params must be an EWIPParams, got {type(params).__name__}")
        if params != self.params:
            self.params = params
            self._sim_broken = True  # rebuild on the next reset

    def _make_sim(self):
        if self.backend == "analytic":
            from ..robots.ewip.analytic import AnalyticSim  # sympy's import: only for the analytic backend

            return AnalyticSim(self.params, num_envs=1, physics_dt=self.physics_dt)
        if self.backend == "mujoco":
            from ..robots.ewip.mujoco_sim import MuJoCoSim  # mujoco is optional

            return MuJoCoSim(self.params, physics_dt=self.physics_dt)
        return EWIPSim(self.params, physics_dt=self.physics_dt, gui=self.render_mode == "human")

    def _set_sim(self, sim) -> None:
        self._sim = sim
        kind = {"analytic": AnalyticRobot, "mujoco": MuJoCoBackend}.get(self.backend, PyBulletBackend)
        self.core.backend = kind(sim)

    @property
    def sim(self):
        """The environment's own simulation (:class:`EWIPSim`, one physics client per env)."""
        if self._sim is None:
            raise RuntimeError("this EWIPEnv is closed")
        return self._sim

    # ------------------------------------------------------------------- reset
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if self._sim is None:
            raise RuntimeError("this EWIPEnv is closed")
        options = {} if options is None else options
        unknown = set(options) - {"state"}
        if unknown:
            raise ValueError(f"EWIPEnv.reset: unknown option(s) {sorted(unknown)}; the only option is 'state'")
        fixed = options.get("state")
        if fixed is not None and not self.disturbances.robot_ranges:
            fixed = self._validate_state(fixed)  # now: a bad state spends no draw (with randomization, below)
        core = self.core
        core.noise_rng = self.np_random   # the sensor noise comes after the episode's draws, from its generator
        # The episode's draws, in their one order (robot, reference, start, push): see .disturbances.
        episode = core.draw(self.np_random, 0, self.params, self.start.scaled(self.reset_noise_scale),
                            fixed_start=fixed)
        if self.disturbances.robot_ranges:
            self.set_params(episode.params)
        if self._sim_broken:
            # After non-finite physics (or new parameters), start from a fresh world rather than trust
            # Bullet's caches.
            self._close_renderer()
            self._sim.close()
            self._set_sim(self._make_sim())
            self._sim_broken = False
        if fixed is not None and self.disturbances.robot_ranges:
            episode = dataclasses.replace(episode, start=self._validate_state(episode.start))  # this episode's robot
        self.last_episode = episode
        core.begin({0: episode})
        first = core.first_info()
        ref = first["reference"]
        info = {
            "time": 0.0, "reference": (float(ref[0]), float(ref[1])),
            "tracking_error_x": float(first["tracking_error_x"]), "tracking_error_z": float(first["tracking_error_z"]),
            "state": first["state"], "action_scale": self.action_scale, "physics_error": False, "model_invalid": False,
        }
        if "observed_state" in first:
            info["observed_state"] = first["observed_state"]
        if self.render_mode == "human":
            self._render_human()
        return core.obs.astype(np.float32), info

    def _validate_state(self, state) -> np.ndarray:
        try:
            s = np.array(state, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"options['state'] must be a sequence of 10 numbers: {exc}") from None
        if s.shape != (STATE_DIM,):
            raise ValueError(f"options['state'] must have shape (10,) in the order {STATE_NAMES}, got {s.shape}")
        if not np.all(np.isfinite(s)):
            raise ValueError(f"options['state'] must be finite, got {s}")
        p = self.params
        if s[1] < p.wheel_radius - 1e-3:
            raise ValueError(f"options['state']: z={float(s[1])} puts the wheel below the ground (its centre rests at "
                             f"z = wheel_radius = {p.wheel_radius} m)")
        if self.backend == "analytic" and abs(s[1] - p.wheel_radius) > 1e-3:
            raise ValueError(f"options['state']: z={float(s[1])}: the analytic model's wheel rolls on the ground "
                             f"(z = wheel_radius = {p.wheel_radius} m); an airborne start needs backend='pybullet'")
        if self.backend == "analytic":   # refused, not changed: PyBullet would keep a slipping start as given
            from ..robots.ewip.analytic import check_rolling  # sympy's import: only for the analytic backend

            check_rolling(s, p.wheel_radius, "options['state']")
        if task.diverged(s):
            raise ValueError(f"options['state']: speeds beyond what the robot can reach (|linear| <= "
                             f"{task.MAX_SPEED['linear']} m/s, |angular| <= {task.MAX_SPEED['angular']} rad/s): {s[5:]}")
        if abs(s[2]) > math.pi / 2:
            raise ValueError(f"options['state']: theta={float(s[2])} is outside the joint limits [-pi/2, pi/2]")
        if not p.link_length_min <= s[4] <= p.link_length_max:
            raise ValueError(
                f"options['state']: l={float(s[4])} is outside [link_length_min, link_length_max] = "
                f"[{p.link_length_min}, {p.link_length_max}]"
            )
        return s

    # -------------------------------------------------------------------- step
    def step(self, action):
        # Read the action as two Python floats (cheap) and check it.
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            a0, a1 = action.tolist()  # the common case (SB3, action_space.sample()), without a copy
        else:
            try:
                a = np.asarray(action, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"EWIPEnv.step: action must be 2 numbers, got {action!r}: {exc}") from None
            if a.shape != (2,):
                raise ValueError(f"EWIPEnv.step: action must have shape (2,), got {a.shape}")
            a0, a1 = a.tolist()
        if not (math.isfinite(a0) and math.isfinite(a1)):
            raise ValueError(f"EWIPEnv.step: action must be finite, got {action!r} (NaN or inf)")
        a0 = -1.0 if a0 < -1.0 else (1.0 if a0 > 1.0 else a0)
        a1 = -1.0 if a1 < -1.0 else (1.0 if a1 > 1.0 else a1)
        if self._sim is None:
            raise RuntimeError("this EWIPEnv is closed")
        reward, terminated, truncated, info = self.core.step(np.array((a0, a1)))
        if info["physics_error"]:
            self._sim_broken = True   # rebuild the simulation on the next reset
        info["action_scale"] = self.action_scale
        if self.render_mode == "human":
            self._render_human()
        return self.core.obs.astype(np.float32), reward, terminated, truncated, info

    # ------------------------------------------------------------------ render
    def render(self):
        if self.render_mode is None:
            gym.logger.warn(
                "EWIPEnv.render() called without a render_mode; pass render_mode='rgb_array' or 'human'"
            )
            return None
        if self.render_mode == "human":
            self._render_human()
            return None
        if self._renderer is None:
            from ..media.render import Renderer  # lazy: only when a frame is asked for

            self._renderer = Renderer(self._drawn_sim())
        self._drawn_sim()   # MuJoCo: its PyBullet mirror set to this step's state
        return self._renderer.render(reference_x=float(self.core.reference_at(self.core.k)[0][0]))

    def _drawn_sim(self):
        return self.sim.mirror() if self.backend == "mujoco" else self.sim

    def _render_human(self) -> None:
        """GUI mode: keep the camera on the robot and pace the simulation at real time."""
        sim = self._sim
        if sim is None:
            return
        x = float(sim.state()[0])
        pybullet.resetDebugVisualizerCamera(
            cameraDistance=1.5, cameraYaw=0.0, cameraPitch=-10.0, cameraTargetPosition=[x, 0.0, 0.25],
            physicsClientId=sim.client_id,
        )
        now = _time.perf_counter()
        if self._last_render_wall is not None:
            wait = self.control_dt - (now - self._last_render_wall)
            if wait > 0:
                _time.sleep(wait)
        self._last_render_wall = _time.perf_counter()

    # ------------------------------------------------------------------- close
    def _close_renderer(self) -> None:
        renderer, self._renderer = self._renderer, None
        if renderer is not None and hasattr(renderer, "close"):
            renderer.close()

    def close(self) -> None:
        """Release the renderer and the physics client (idempotent)."""
        self._close_renderer()
        sim, self._sim = self._sim, None
        if sim is not None:
            sim.close()

