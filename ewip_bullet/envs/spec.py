"""One env spec: the settings and the disturbances of the E-WIP task, checked once.

:class:`EnvSpec` is a frozen, typed record of what :class:`~ewip_bullet.envs.ewip_env.EWIPEnv`,
:class:`~ewip_bullet.envs.vector.EWIPVectorEnv` and :class:`~ewip_bullet.envs.jax_env.JaxEWIPEnv`
share: the robot, the reference, the control and physics periods, the observation options, the
reward, the bounds, the backend and the per-episode disturbances. Each env takes one
(``EWIPEnv(spec)``, ``EWIPVectorEnv(n, spec)``, ``JaxEWIPEnv(n, spec)``); their keyword arguments
are a thin layer that builds it, so ``gymnasium.make("EWIP-EH-v0", control_dt=0.01)`` and the
training configs' ``env_kwargs`` keep working. A config is checked without building an env by
:meth:`EnvSpec.from_kwargs`::

    EnvSpec.from_kwargs("EWIP-EH-v0", control_dt=0.01, x_error_weight=1.0,
                        disturbances=[{"push": {"impulse": [0.02, 0.04]}}])

The fields and their meaning are the table of :mod:`ewip_bullet.envs.ewip_env`; what only one env
has (``render_mode``; ``num_envs`` and ``autoreset_mode``; the JAX banks) stays that env's argument.
``disturbances`` are the config names of :mod:`ewip_bullet.envs.wrappers` (``robot_randomization``,
``reference_sampler``, ``start_states``, ``push``, ``observation_noise``), read by the same readers
as the wrappers, with their messages.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .. import schema, task
from ..robots.ewip.params import EWIPParams
from ..task import DEFAULT_START, ActionFilter, Observation, Reward, StartDistribution
from ..trajectory import PAPER_TRAJECTORY, Trajectory
from .disturbances import READERS, Disturbances
from .wrappers import check_wrapper_specs

__all__ = ["EnvSpec", "BACKENDS", "ENV_IDS", "JUMP_ENV_ID", "JUMP_ENV_KWARGS", "JUMP_ONLY_KWARGS"]

#: The physics an env can run: PyBullet (the default), MuJoCo (the same URDF), the analytic model.
BACKENDS = ("pybullet", "mujoco", "analytic")
#: The tracking task's registered ids (both backends, and the batched env) and their default keyword arguments.
ENV_IDS = {"EWIP-v0": {"error_history": 0}, "EWIP-EH-v0": {"error_history": 6}}
#: The terrain task (PyBullet only) and its defaults.
JUMP_ENV_ID = "EWIP-Jump-v0"
JUMP_ENV_KWARGS = {"error_history": 6, "control_dt": 0.01}
#: The terrain task's own arguments (checked by :class:`~ewip_bullet.envs.jump.EWIPJumpEnv`, not a spec's).
JUMP_ONLY_KWARGS = ("terrain", "stall_time", "stall_speed")


@dataclass(frozen=True)
class EnvSpec:
    """The E-WIP task's settings and disturbances (see the module docstring), checked when built.

    ``reward`` may be given as a kind, a mapping of :class:`~ewip_bullet.task.Reward` fields or a
    ``Reward``: it is held as the ``Reward``. ``disturbances`` is a ``[{name: {args}}, …]`` list,
    held as a tuple of ``(name, args)``.
    """

    params: EWIPParams = EWIPParams()
    trajectory: Trajectory = PAPER_TRAJECTORY
    control_dt: float = task.DEFAULT_CONTROL_DT
    physics_dt: float = 1e-3
    error_history: int = 0
    reset_noise_scale: float = 1.0
    start: StartDistribution = DEFAULT_START
    reward: Reward = Reward()
    max_abs_theta: float = task.FALL_ANGLE
    max_abs_x: float = task.MAX_ABS_X
    backend: str = "pybullet"
    relative_observation: bool = False
    reference_preview: tuple[int, ...] = ()
    integral_error: bool = False
    action_filter: float = 0.0
    disturbances: tuple[tuple[str, Mapping[str, Any]], ...] = ()
    #: Physics steps per control step (derived).
    n_substeps: int = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.params, EWIPParams):
            raise TypeError(f"params must be an EWIPParams, got {type(self.params).__name__}")
        if not isinstance(self.trajectory, Trajectory):
            raise TypeError(f"trajectory must be a Trajectory, got {type(self.trajectory).__name__}")
        if not isinstance(self.start, StartDistribution):
            raise TypeError(f"start must be a StartDistribution, got {type(self.start).__name__}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        physics_dt, control_dt = self.physics_dt, self.control_dt
        if not (_is_real(physics_dt) and 0 < physics_dt <= 0.05):
            raise ValueError(f"physics_dt must be in (0, 0.05] s, got {physics_dt!r}")
        if not (_is_real(control_dt) and control_dt > 0):
            raise ValueError(f"control_dt must be positive, got {control_dt!r}")
        n_substeps = round(control_dt / physics_dt)
        if n_substeps < 1 or abs(n_substeps * physics_dt - control_dt) > 1e-9 * control_dt:
            raise ValueError(
                f"control_dt ({control_dt!r}) must be a positive integer multiple of physics_dt ({physics_dt!r})")
        if not (_is_real(self.reset_noise_scale) and self.reset_noise_scale >= 0):
            raise ValueError(f"reset_noise_scale must be a non-negative number, got {self.reset_noise_scale!r}")
        for name in ("max_abs_theta", "max_abs_x"):
            # inf is allowed: no bound (the runner uses it for |x|)
            schema.number(getattr(self, name), name, lo=0, lo_open=True, allow_inf=True)
        if not isinstance(self.integral_error, (bool, np.bool_)):
            raise ValueError(f"integral_error must be true or false, got {self.integral_error!r}")
        # The observation and the reward check their own arguments (error_history, preview, weights, kind).
        observation = self._observation(float(control_dt))
        reward = Reward.from_spec(self.reward)
        ActionFilter.from_options({"action_filter": self.action_filter, "control_dt": control_dt})
        given = self.disturbances
        if isinstance(given, tuple):   # a spec's own (name, args) pairs (spec.replace) read as the config's list
            given = [{item[0]: item[1]} if isinstance(item, tuple) and len(item) == 2 else item for item in given]
        disturbances = tuple(check_wrapper_specs(given, "disturbances"))
        normal = dict(control_dt=float(control_dt), physics_dt=float(physics_dt), n_substeps=int(n_substeps),
                      error_history=observation.error_history, relative_observation=observation.relative,
                      reference_preview=observation.preview, integral_error=bool(self.integral_error),
                      reset_noise_scale=float(self.reset_noise_scale), reward=reward,
                      max_abs_theta=float(self.max_abs_theta), max_abs_x=float(self.max_abs_x),
                      disturbances=disturbances)
        for name, value in normal.items():
            object.__setattr__(self, name, value)
        self.new_disturbances()   # checks every disturbance's arguments, with the wrappers' messages

    def _observation(self, control_dt: float) -> Observation:
        return Observation(self.error_history, relative=self.relative_observation,
                           preview=self.reference_preview or (),
                           integral_dt=control_dt if self.integral_error else None)

    # ------------------------------------------------------------ building
    @classmethod
    def from_kwargs(cls, env_id: str | None = None, /, **kwargs: Any) -> "EnvSpec":
        """The spec of an env's keyword arguments (``gymnasium.make``'s, a config's ``env_kwargs``), with the
        defaults of the registered ``env_id`` (``EWIP-v0``, ``EWIP-EH-v0``; ``EWIP-Jump-v0``, whose own
        :data:`JUMP_ONLY_KWARGS` are left to its env) under them. ``reward`` may be a kind, a mapping or a
        ``Reward``, and any :class:`~ewip_bullet.task.Reward` field is a shorthand over it
        (``x_error_weight=1.0``). ``trajectory`` may be given as waypoint rows ``[[t, x, z], …]``."""
        if env_id is not None:
            known = {**ENV_IDS, JUMP_ENV_ID: JUMP_ENV_KWARGS}
            if env_id not in known:
                raise ValueError(f"env_id must be an E-WIP env, one of {sorted(known)}; got {env_id!r}")
            if env_id == JUMP_ENV_ID:
                kwargs = {k: v for k, v in kwargs.items() if k not in JUMP_ONLY_KWARGS}
            kwargs = {**known[env_id], **kwargs}
        if isinstance(kwargs.get("trajectory"), (list, tuple)):
            kwargs["trajectory"] = Trajectory.from_waypoints(kwargs["trajectory"], name="config")
        names = {f.name for f in dataclasses.fields(cls) if f.init}
        settings = {k: v for k, v in kwargs.items() if k in names}
        reward_terms = {k: v for k, v in kwargs.items() if k not in names}
        if reward_terms:   # unknown names are refused here, naming them
            settings["reward"] = Reward.from_spec(settings.get("reward", "default"), **reward_terms)
        return cls(**settings)

    @classmethod
    def resolve(cls, spec: "EnvSpec | None", kwargs: Mapping[str, Any], where: str,
                **defaults: Any) -> "EnvSpec":
        """An env constructor's spec: ``spec`` itself, or (None) the one its keyword arguments build over
        ``defaults``. Both at once is refused: which would win is not obvious."""
        if spec is None:
            return cls.from_kwargs(**{**defaults, **kwargs})
        if not isinstance(spec, cls):
            raise TypeError(f"{where}: spec must be an EnvSpec, got {type(spec).__name__}")
        if kwargs:
            raise ValueError(f"{where}: pass an EnvSpec or keyword arguments, not both (got a spec and "
                             f"{sorted(kwargs)}); use spec.replace(...) to change a spec")
        return spec

    def replace(self, **changes: Any) -> "EnvSpec":
        """A copy with ``changes`` (checked as a new spec)."""
        return dataclasses.replace(self, **changes)

    # ------------------------------------------------------------- derived
    def new_observation(self) -> Observation:
        """A fresh observation builder (it holds its episode's history, so each env has its own)."""
        return self._observation(self.control_dt)

    @property
    def obs_dim(self) -> int:
        """Entries of the observation: 10 + 2·error_history + len(reference_preview) + integral_error."""
        return task.STATE_DIM + 2 * self.error_history + len(self.reference_preview) + int(self.integral_error)

    @property
    def action_scale(self) -> tuple[float, float]:
        """``(tau_max, f_in_max)`` of the nominal robot: the action's unit maps to these [N·m], [N]."""
        return float(self.params.tau_max), float(self.params.f_in_max)

    @property
    def action_low_pass(self) -> ActionFilter | None:
        """The action's low-pass filter (None: ``action_filter`` 0, none)."""
        return ActionFilter.from_options({"action_filter": self.action_filter, "control_dt": self.control_dt})

    def new_disturbances(self) -> Disturbances:
        """A fresh :class:`Disturbances` read from ``disturbances`` (the env's own: wrappers add to it)."""
        d = Disturbances()
        for i, (name, args) in enumerate(self.disturbances):
            if name not in READERS:   # step_randomization: the terrain env's own wrapper
                raise ValueError(f"disturbances[{i}] ({name}): StepRandomization: the tracking env has no step "
                                 "to randomize; it is for EWIP-Jump-v0")
            try:
                READERS[name](d, self.params, **args)
            except (TypeError, ValueError) as err:
                raise ValueError(f"disturbances[{i}] ({name}): {err}") from None
        return d

    @property
    def start_distribution(self) -> StartDistribution:
        """Where episodes start, before ``reset_noise_scale``: a ``start_states`` disturbance's, else ``start``."""
        return self.new_disturbances().start or self.start

    def episode_start(self) -> StartDistribution:
        """The start distribution episodes draw from: :attr:`start_distribution` times ``reset_noise_scale``."""
        return self.start_distribution.scaled(self.reset_noise_scale)


def _is_real(value) -> bool:
    return (not isinstance(value, bool)) and isinstance(value, (int, float, np.integer, np.floating)) \
        and math.isfinite(value)
