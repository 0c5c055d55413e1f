"""Training configs: RL-Zoo-like YAML, one file per variant, keyed by algorithm.

A config file holds exactly one top-level key, the algorithm (``ddpg``, ``td3``, ``sac`` or ``ppo``, for both
learners), mapping to its settings::

    ddpg:
      env_id: EWIP-EH-v0
      env_kwargs: {control_dt: 0.05}
      n_timesteps: 1.0e6
      learning_rate_actor: 1.0e-5
      learning_rate_critic: 1.0e-4
      buffer_size: 1000000
      gamma: 0.99
      noise_type: normal
      noise_std: 0.1

A variant of another config names it and gives only what it changes, deep-merged over the base's settings
(:func:`ewip_bullet.schema.load_yaml_file`; a run records the resolved config)::

    extends: ppo_eh_tuned.yaml      # relative to this file
    ppo:
      env_id: EWIP-v0

Keys are checked strictly: every key must be either one of the run settings
(:class:`RunSettings`) or a constructor argument of the Stable-Baselines3
algorithm (of the jitted learner with ``learner: jax``); anything else is an error that names the key (a
typo never falls back silently to a default). Every value is checked through :mod:`ewip_bullet.schema`: the
run settings by their declared types and bounds, the learner settings by :data:`SETTING_BOUNDS`.
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Union

from .. import schema
from ..envs import ENV_IDS, EWIP2_ENV_IDS, JUMP_ENV_ID, EnvSpec, EWIPEnv
from ..envs.jax_env import JaxEWIPEnv
from ..envs.vector import EWIPVectorEnv
from ..envs.wrappers import check_wrapper_specs
from ..limits import MAX_ROBOTS
from .warm_start import parse_warm_start

#: What ``learner: sb3`` trains (SB3's classes; DDPG is :class:`~.ddpg.SplitLRDDPG`).
ALGORITHMS = ("ddpg", "td3", "sac", "ppo")
#: What ``learner: jax`` trains.
JAX_ALGORITHMS = ("ddpg", "td3", "sac", "ppo")
LEARNERS = ("sb3", "jax")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
BACKENDS = ("pybullet", "analytic")
#: The envs' own arguments beside their spec (the JAX env's banks, a render mode): left to the env to check.
ENV_OWN_KWARGS = frozenset().union(*(inspect.signature(env.__init__).parameters for env in (
    EWIPEnv, EWIPVectorEnv, JaxEWIPEnv))) - {"self", "spec", "num_envs", "kwargs"}
#: The keys of ``normalize:`` (VecNormalize's arguments; the jitted learner's normaliser takes the same).
NORMALIZE_KEYS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")


@dataclass(frozen=True)
class RunSettings:
    """The settings of the run itself (not passed to the learner), with their defaults and bounds."""

    env_id: str = field(metadata={"non_empty": True})   # gymnasium id, e.g. EWIP-v0 / EWIP-EH-v0 (required)
    n_timesteps: int = field(metadata={"lo": 1})         # total env steps (required)
    env_kwargs: dict = field(default_factory=dict)       # passed to gymnasium.make (control_dt, error_history, ...)
    n_envs: int = field(default=1, metadata={"lo": 1, "hi": MAX_ROBOTS})   # parallel environments
    #: "subproc" (SubprocVecEnv) or "dummy" (in-process) when n_envs > 1.
    vec_env: str = field(default="subproc", metadata={"choices": ("subproc", "dummy")})
    policy: str = "MlpPolicy"
    normalize: Union[bool, dict, None] = False   # VecNormalize: false, true, or a mapping of NORMALIZE_KEYS
    #: Off-policy exploration: null, "normal" or "ornstein-uhlenbeck" ...
    noise_type: Union[str, None] = field(default=None, metadata={"choices": NOISE_TYPES})
    noise_std: float = field(default=0.1, metadata={"lo": 0})   # ... its std, in normalised action units ([-1, 1])
    eval_freq: int = field(default=10_000, metadata={"lo": 1})          # env steps between evaluations
    checkpoint_freq: int = field(default=50_000, metadata={"lo": 1})    # env steps between checkpoints
    stop_on_success: bool = False   # stop once an evaluation completes the paper trajectory
    #: Training episodes start at rest at x ~ U[lo, hi] (exploring starts; short for a start_states wrapper);
    #: null: the env's own start.
    start_x_range: Union[tuple[float, float], None] = None
    #: Disturbance wrappers of ewip_bullet.envs.wrappers, in order:
    #: [{reference_sampler: {...}}, {robot_randomization: {bob_mass: [0.8, 1.2]}}, ...]
    wrappers: list = field(default_factory=list)
    #: "pybullet", or "analytic": the batched no-slip model (fast; check in PyBullet).
    backend: str = field(default="pybullet", metadata={"choices": BACKENDS})
    #: Evaluation episodes on the paper trajectory: the first from rest, the others from the env's start noise
    #: (seeds 1, 2, ...); success = all succeed.
    eval_episodes: int = field(default=1, metadata={"lo": 1})
    torch_threads: int = field(default=1, metadata={"lo": 1})   # torch intra-op threads (2 cores for everything)
    #: "sb3" (Stable-Baselines3, torch) or "jax": the jitted learner on the JAX env (ewip_bullet.training.jax;
    #: backend analytic; ddpg, td3, sac or ppo).
    learner: str = field(default="sb3", metadata={"choices": LEARNERS})
    #: PPO only: behaviour cloning + DAgger of a scripted expert before PPO learns
    #: (ewip_bullet.training.warm_start.WarmStart: expert, episodes, dagger_iterations, ...).
    warm_start: Any = None


#: The run settings' names and defaults (None: required).
RUN_KEYS: dict[str, Any] = {
    f.name: (None if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
             else f.default if f.default is not dataclasses.MISSING else f.default_factory())
    for f in dataclasses.fields(RunSettings)}

#: DDPG takes separate actor and critic learning rates instead of SB3's single one.
DDPG_KEYS: dict[str, Any] = {"learning_rate_actor": 1e-3, "learning_rate_critic": 1e-3}

#: The learner settings' types and bounds (SB3's names, which the jitted learner shares), checked for both
#: learners before any run folder exists, so that a value a learner would only reject mid-training
#: (``gamma: "high"``) is refused with the key's name. A learning rate of 0 is a frozen network (tests).
SETTING_BOUNDS: dict[str, tuple[type, dict[str, Any]]] = {
    **{k: (float, {"lo": 0, "hi": 1}) for k in ("gamma", "gae_lambda")},
    "tau": (float, {"lo": 0, "lo_open": True, "hi": 1}),
    **{k: (float, {"lo": 0}) for k in ("learning_rate", "learning_rate_actor", "learning_rate_critic", "vf_coef",
                                       "ent_coef", "target_policy_noise", "target_noise_clip")},
    **{k: (float, {"lo": 0, "lo_open": True}) for k in ("clip_range", "max_grad_norm")},
    **{k: (int, {"lo": 1}) for k in ("n_steps", "batch_size", "n_epochs", "buffer_size", "policy_delay",
                                     "gradient_steps", "sde_sample_freq")},
    "learning_starts": (int, {"lo": 0}),
    **{k: (bool, {}) for k in ("use_sde", "normalize_advantage", "optimize_memory_usage")},
}
#: SB3's "as many as env steps" (gradient_steps) and "only at a rollout's start" (sde_sample_freq).
_SB3_MINUS_ONE = ("gradient_steps", "sde_sample_freq")
#: The types and bounds of ``normalize:``'s values.
NORMALIZE_BOUNDS: dict[str, tuple[type, dict[str, Any]]] = {
    "norm_obs": (bool, {}), "norm_reward": (bool, {}), "gamma": (float, {"lo": 0, "hi": 1}),
    **{k: (float, {"lo": 0, "lo_open": True}) for k in ("clip_obs", "clip_reward", "epsilon")}}

#: Constructor arguments that the runner sets itself and a config may not.
_RESERVED = {"self", "policy", "env", "tensorboard_log", "verbose", "seed", "device",
             "_init_setup_model", "action_noise", "kwargs"}

_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")


class ConfigError(ValueError):
    """A training config is malformed (unknown key, wrong type, missing value)."""


def algorithm_class(algo: str):
    """The SB3 class trained for ``algo`` (our split-learning-rate DDPG for ``ddpg``)."""
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")
    if algo == "ddpg":
        from .ddpg import SplitLRDDPG   # SB3 loads torch: only an SB3 run needs it

        return SplitLRDDPG
    import stable_baselines3   # SB3 loads torch: only an SB3 run needs it

    return {"td3": stable_baselines3.TD3, "sac": stable_baselines3.SAC, "ppo": stable_baselines3.PPO}[algo]


def hyperparameter_keys(algo: str) -> set[str]:
    """The SB3 constructor arguments a config may set for ``algo``."""
    cls = algorithm_class(algo)
    if algo == "ddpg":
        from stable_baselines3 import DDPG   # SB3 loads torch: only an SB3 run needs it

        names = set(inspect.signature(DDPG.__init__).parameters) - {"learning_rate"}
    else:
        names = set(inspect.signature(cls.__init__).parameters)
    return names - _RESERVED


@dataclass
class TrainConfig:
    """A parsed, checked config. ``hyperparams`` go to the SB3 constructor."""

    algo: str
    env_id: str
    env_kwargs: dict[str, Any]
    n_timesteps: int
    n_envs: int
    vec_env: str
    policy: str
    normalize: dict[str, Any] | None
    noise_type: str | None
    noise_std: float
    eval_freq: int
    checkpoint_freq: int
    stop_on_success: bool
    torch_threads: int
    start_x_range: list[float] | None = None
    wrappers: list[dict[str, Any]] = field(default_factory=list)
    backend: str = "pybullet"
    eval_episodes: int = 1
    learner: str = "sb3"
    warm_start: Any = None          # a warm_start.WarmStart, or None
    hyperparams: dict[str, Any] = field(default_factory=dict)
    raw: dict[str, Any] = field(default_factory=dict)
    source: str = ""

    def to_dict(self) -> dict[str, Any]:
        """The config as written (a YAML-able dict keyed by algorithm)."""
        return copy.deepcopy(self.raw)


def load_config(path: str | Path) -> TrainConfig:
    """Read and check a YAML config file (its ``extends:`` base resolved: :func:`ewip_bullet.schema.load_yaml_file`)."""
    path = Path(path)
    try:
        data = schema.load_yaml_file(path, "config file", extends=True)
    except (FileNotFoundError, ValueError) as err:
        raise ConfigError(str(err)) from None
    return parse_config(data, source=str(path))


def parse_config(data: Any, source: str = "<config>") -> TrainConfig:
    """Check a config dict ``{algo: {key: value}}`` and build a :class:`TrainConfig`."""
    algo, body, learner = _algorithm_and_learner(data, source)
    where = f"{source}: {algo}"
    run, hp = _split(algo, body, learner, source)
    try:
        settings = schema.parse_dataclass(RunSettings, run, where, top=True)
        check_learner_values(algo, hp, learner, where)
        norm = _normalize(settings.normalize, where)
        wrappers = check_wrapper_specs(settings.wrappers, f"{where}: wrappers")
        warm_start = parse_warm_start(settings.warm_start, where, settings.env_id, algo)
    except ConfigError:
        raise
    except ValueError as err:
        raise ConfigError(str(err)) from None
    start_x_range = None if settings.start_x_range is None else [float(v) for v in settings.start_x_range]
    if start_x_range is not None:
        wrappers.append(("start_states", {"x_range": start_x_range}))
    _check_combinations(algo, settings, hp, warm_start, where)
    if learner == "jax":
        from .jax.settings import build_settings   # the jitted learner's modules load jax

        build_settings(algo, hp, norm, settings.noise_type, settings.noise_std, where, ConfigError)

    # Values that YAML cannot express directly.
    for k in ("buffer_size", "learning_starts", "batch_size", "n_steps", "n_epochs", "gradient_steps"):
        if k in hp and isinstance(hp[k], float) and hp[k].is_integer():
            hp[k] = int(hp[k])
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])

    return TrainConfig(
        algo=algo, env_id=settings.env_id, env_kwargs=dict(settings.env_kwargs), n_timesteps=settings.n_timesteps,
        n_envs=settings.n_envs, vec_env=settings.vec_env, policy=settings.policy, normalize=norm,
        noise_type=settings.noise_type, noise_std=settings.noise_std, eval_freq=settings.eval_freq,
        checkpoint_freq=settings.checkpoint_freq, stop_on_success=settings.stop_on_success,
        torch_threads=settings.torch_threads, start_x_range=start_x_range,
        wrappers=[{name: args} for name, args in wrappers], backend=settings.backend,
        eval_episodes=settings.eval_episodes, learner=learner, warm_start=warm_start, hyperparams=hp,
        raw={algo: copy.deepcopy(body)}, source=source,
    )


def _algorithm_and_learner(data: Any, source: str) -> tuple[str, dict[str, Any], str]:
    """The config's algorithm, its settings and its learner, each checked against the others."""
    if not isinstance(data, dict) or len(data) != 1:
        raise ConfigError(f"{source}: a config has exactly one top-level key, the algorithm "
                          f"({' or '.join(ALGORITHMS)}); got {list(data) if isinstance(data, dict) else data!r}")
    (algo, body), = data.items()
    if not isinstance(body, dict):
        raise ConfigError(f"{source}: {algo}: expected a mapping of settings, got {body!r}")
    try:
        learner = schema.check_value(body.get("learner", "sb3"), str, f"{source}: {algo}: learner",
                                     {"choices": LEARNERS})
    except ValueError as err:
        raise ConfigError(str(err)) from None
    known = JAX_ALGORITHMS if learner == "jax" else ALGORITHMS
    if algo not in known:
        raise ConfigError(f"{source}: unknown algorithm {algo!r} for learner {learner}; choose from {', '.join(known)}")
    return algo, body, learner


def _split(algo: str, body: dict[str, Any], learner: str, source: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``body`` as its run settings and its learner settings (DDPG's two learning rates defaulted); a key that
    is neither is an error naming it."""
    if learner == "jax":
        from .jax.settings import hyperparameter_keys as jax_keys   # the jitted learner's modules load jax

        allowed_hp, extra = jax_keys(algo), {}
    else:
        allowed_hp = hyperparameter_keys(algo)
        extra = DDPG_KEYS if algo == "ddpg" else {}
    unknown = [k for k in body if k not in RUN_KEYS and k not in allowed_hp and k not in extra]
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) for {algo}"
                          f"{' (learner jax)' if learner == 'jax' else ''}: {', '.join(map(repr, unknown))}")
    run = {k: copy.deepcopy(v) for k, v in body.items() if k in RUN_KEYS}
    hp = {k: v for k, v in body.items() if k not in RUN_KEYS}
    for k, v in extra.items():
        hp.setdefault(k, v)
    return run, hp


def _normalize(value: Any, where: str) -> dict[str, Any] | None:
    """``normalize:`` as VecNormalize's keyword arguments (``{}`` for true), or None for none."""
    if value is True:
        return {}
    if value is False or value is None:
        return None
    schema.require_known_keys(value, NORMALIZE_KEYS, f"{where}: normalize")
    for k, v in value.items():
        kind, bounds = NORMALIZE_BOUNDS[k]
        schema.check_value(v, kind, f"{where}: normalize.{k}", bounds)
    return value


def _check_combinations(algo: str, s: RunSettings, hp: dict[str, Any], warm_start: Any, where: str) -> None:
    """The rules that tie settings together (each value alone is checked already)."""
    def refuse(msg: str) -> None:
        raise ConfigError(f"{where}: {msg}")

    known_envs = sorted(ENV_IDS) + [JUMP_ENV_ID] + sorted(EWIP2_ENV_IDS)
    if s.env_id not in known_envs:
        refuse(f"env_id must be an E-WIP env, one of {known_envs}; got {s.env_id!r}")
    if "backend" in s.env_kwargs:
        refuse("choose the backend with the run key 'backend', not env_kwargs")
    if s.env_id in EWIP2_ENV_IDS:
        _check_velocity_task(s, warm_start, refuse)
    else:
        try:   # the env's settings checked as the envs check them, without building one
            EnvSpec.from_kwargs(s.env_id, **{k: v for k, v in s.env_kwargs.items() if k not in ENV_OWN_KWARGS})
        except (TypeError, ValueError) as err:
            refuse(f"env_kwargs: {err}")
    if algo in ("ppo", "sac") and s.noise_type is not None:
        refuse(f"noise_type is for DDPG/TD3 ({algo.upper()} explores with its own policy)")
    if s.env_id == JUMP_ENV_ID and (s.backend != "pybullet" or s.learner != "sb3"):
        refuse(f"{JUMP_ENV_ID} runs in PyBullet only (backend: pybullet, learner: sb3): the analytic model cannot jump")
    if warm_start is not None and s.learner != "sb3":
        refuse("warm_start runs with learner: sb3")
    if algo == "ppo":
        rollout = int(hp.get("n_steps", 2048)) * s.n_envs
        if int(hp.get("batch_size", 64)) > rollout:
            refuse(f"batch_size {hp.get('batch_size', 64)} is larger than a rollout (n_steps x n_envs = {rollout})")
    if s.learner == "jax" and s.backend != "analytic":
        refuse("learner: jax trains on the JAX env of the analytic model: set backend: analytic (evaluations "
               "still run in PyBullet)")
    act = (hp.get("policy_kwargs") or {}).get("activation_fn")
    if s.learner == "sb3" and act is not None and act not in _ACTIVATIONS:
        refuse(f"policy_kwargs.activation_fn must be one of {_ACTIVATIONS}, got {act!r}")


def _check_velocity_task(s: RunSettings, warm_start: Any, refuse) -> None:
    """The two-wheeled velocity task's rules: Stable-Baselines3 in PyBullet, or the jitted learner on the robot's
    analytic model (:class:`~ewip_bullet.envs.jax_ewip2_env.JaxEWIP2Env`, flat ground: no push, no terrain), its
    disturbances as the env's own arguments (``push``, ``terrain``, ``reset_noise_scale``; the wrappers are the
    planar robot's), and ``env_kwargs`` as the env checks them (one env built and closed)."""
    if (s.learner, s.backend) not in (("sb3", "pybullet"), ("jax", "analytic")):
        refuse(f"{s.env_id} trains with learner: sb3 and backend: pybullet, or learner: jax and backend: analytic "
               f"(the robot's JAX env); got learner: {s.learner}, backend: {s.backend}")
    if s.learner == "jax":
        from ..envs.jax_ewip2_env import REFUSED   # no jax import: the module imports it only to build an env

        for name, why in REFUSED.items():
            if s.env_kwargs.get(name) is not None:
                refuse(f"env_kwargs: {name}: {why}; the JAX env is the analytic model on planes (train it with "
                       f"learner: sb3, backend: pybullet)")
    if s.wrappers:
        refuse(f"wrappers are the planar robot's; {s.env_id} takes its disturbances as env_kwargs (push, terrain, "
               f"reset_noise_scale)")
    if warm_start is not None:
        refuse(f"warm_start's experts are the planar robot's, not {s.env_id}'s")
    from ..envs.ewip2_env import EWIP2VelocityEnv   # builds a PyBullet world: only for this task's configs

    try:
        EWIP2VelocityEnv(**{**EWIP2_ENV_IDS[s.env_id], **s.env_kwargs}).close()
    except (TypeError, ValueError) as err:
        refuse(f"env_kwargs: {err}")


def check_learner_values(algo: str, hp: dict[str, Any], learner: str, where: str) -> None:
    """Check the types and ranges of the learner settings a config gives (:data:`SETTING_BOUNDS`, the train
    frequency and the network), raising ``ValueError`` naming the key; the jitted learner's own rules (which
    keys it takes, and how) are :func:`ewip_bullet.training.jax.settings.build_settings`'."""
    for k, v in hp.items():
        if k not in SETTING_BOUNDS or (k == "ent_coef" and algo == "sac"):   # SAC's: "auto" or "auto_<init>"
            continue
        if v == -1 and (k == "sde_sample_freq" or (k == "gradient_steps" and learner == "sb3")):
            continue   # SB3's "as many as env steps" / "only at a rollout's start"
        kind, bounds = SETTING_BOUNDS[k]
        schema.check_value(v, kind, f"{where}: {k}", bounds)
    tf = hp.get("train_freq", 1)
    ok = (isinstance(tf, int) and not isinstance(tf, bool) and tf >= 1) or (
        isinstance(tf, (list, tuple)) and len(tf) == 2 and isinstance(tf[0], int) and not isinstance(tf[0], bool)
        and tf[0] >= 1 and tf[1] in ("step", "episode"))
    if not ok:
        raise ValueError(f"{where}: train_freq: must be a positive integer or [n, step|episode], got {tf!r}")
    pk = hp.get("policy_kwargs") or {}
    if not isinstance(pk, dict):
        raise ValueError(f"{where}: policy_kwargs must be a mapping, got {pk!r}")
    arch = pk.get("net_arch")
    if isinstance(arch, dict):
        for part, v in arch.items():
            if part not in ("pi", "vf", "qf"):
                raise ValueError(f"{where}: policy_kwargs.net_arch: takes pi, vf (and qf), got {part!r}")
            schema.layer_sizes(v, f"{where}: policy_kwargs.net_arch.{part}")
    elif arch is not None:
        schema.layer_sizes(arch, f"{where}: policy_kwargs.net_arch")
    if "log_std_init" in pk:
        schema.number(pk["log_std_init"], f"{where}: policy_kwargs.log_std_init", lo=-20, hi=2)


def build_policy_kwargs(policy_kwargs: dict[str, Any] | None) -> dict[str, Any] | None:
    """Turn YAML policy_kwargs into SB3's (activation names into torch classes)."""
    if policy_kwargs is None:
        return None
    import torch.nn as nn   # torch: heavy, only an SB3 run needs it

    out = dict(policy_kwargs)
    names = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU,
             "silu": nn.SiLU, "gelu": nn.GELU}
    if "activation_fn" in out:
        out["activation_fn"] = names[out["activation_fn"]]
    return out
