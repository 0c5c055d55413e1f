"""Training configs: RL-Zoo-like YAML, one file per variant, keyed by algorithm.

A config file holds exactly one top-level key, the algorithm (``ddpg`` or ``ppo``),
mapping to its settings::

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

Keys are checked strictly: every key must be either one of the run settings
below (:data:`RUN_KEYS`) or a constructor argument of the Stable-Baselines3
algorithm; anything else is an error that names the key (a typo never falls back
silently to a default).
"""

from __future__ import annotations

import copy
import inspect
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import checks
from ..limits import MAX_ROBOTS
from ..envs.wrappers import check_wrapper_specs

#: Settings of the run itself (not passed to the SB3 constructor), with their defaults.
RUN_KEYS: dict[str, Any] = {
    "env_id": None,                # gymnasium id, e.g. EWIP-v0 / EWIP-EH-v0 (required)
    "env_kwargs": {},              # passed to gymnasium.make (control_dt, error_history, ...)
    "n_timesteps": None,           # total env steps (required)
    "n_envs": 1,                   # parallel environments
    "vec_env": "subproc",          # "subproc" (SubprocVecEnv) or "dummy" (in-process) when n_envs > 1
    "policy": "MlpPolicy",
    "normalize": False,            # VecNormalize: false, true, or a dict of VecNormalize kwargs
    "noise_type": None,            # off-policy exploration: null, "normal" or "ornstein-uhlenbeck"
    "noise_std": 0.1,              # its standard deviation, in normalised action units ([-1, 1])
    "eval_freq": 10_000,           # env steps between evaluations on the paper trajectory
    "checkpoint_freq": 50_000,     # env steps between checkpoints
    "stop_on_success": False,      # stop once an evaluation completes the paper trajectory
    "start_x_range": None,         # training episodes start at rest at x ~ U[lo, hi] (exploring starts;
                                   # short for a start_states wrapper); null: the env's own start.
    "wrappers": [],                # disturbance wrappers of ewip_bullet.envs.wrappers, in order:
                                   # [{reference_sampler: {...}}, {robot_randomization: {bob_mass: [0.8, 1.2]}}, ...]
    "backend": "pybullet",         # "pybullet", or "analytic": the batched no-slip model (fast; check in PyBullet)
    "eval_episodes": 1,            # evaluation episodes on the paper trajectory: the first from rest, the
                                   # others from the env's start noise (seeds 1, 2, ...); success = all succeed
    "torch_threads": 1,            # torch intra-op threads (1: the machine has 2 cores for everything)
    "learner": "sb3",              # "sb3" (Stable-Baselines3, torch) or "jax": the jitted learner on the JAX env
                                   # (ewip_bullet.training.fast; backend analytic; ddpg, td3, sac or ppo)
    "warm_start": None,            # PPO only: behaviour cloning + DAgger of a scripted expert before PPO learns
                                   # (ewip_bullet.training.warm_start.WarmStart: expert, episodes, dagger_iterations, ...)
}

#: DDPG takes separate actor and critic learning rates instead of SB3's single one.
DDPG_KEYS: dict[str, Any] = {"learning_rate_actor": 1e-3, "learning_rate_critic": 1e-3}

#: Constructor arguments that the runner sets itself and a config may not.
_RESERVED = {"self", "policy", "env", "tensorboard_log", "verbose", "seed", "device",
             "_init_setup_model", "action_noise", "kwargs"}

ALGORITHMS = ("ddpg", "ppo")
#: What ``learner: jax`` trains.
JAX_ALGORITHMS = ("ddpg", "td3", "sac", "ppo")
LEARNERS = ("sb3", "jax")

_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")


class ConfigError(ValueError):
    """A training config is malformed (unknown key, wrong type, missing value)."""


def algorithm_class(algo: str):
    """The SB3 class trained for ``algo`` (our split-learning-rate DDPG for ``ddpg``)."""
    if algo == "ddpg":
        from .ddpg import SplitLRDDPG

        return SplitLRDDPG
    if algo == "ppo":
        from stable_baselines3 import PPO

        return PPO
    raise ConfigError(f"unknown algorithm {algo!r}; choose from {', '.join(ALGORITHMS)}")


def hyperparameter_keys(algo: str) -> set[str]:
    """The SB3 constructor arguments a config may set for ``algo``."""
    cls = algorithm_class(algo)
    if algo == "ddpg":
        from stable_baselines3 import DDPG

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
    """Read and check a YAML config file."""
    path = Path(path)
    from .._validate import load_yaml

    try:
        data = load_yaml(path.read_text(), str(path))
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except ValueError as err:
        raise ConfigError(str(err)) from None
    return parse_config(data, source=str(path))


def parse_config(data: Any, source: str = "<config>") -> TrainConfig:
    """Check a config dict ``{algo: {key: value}}`` and build a :class:`TrainConfig`."""
    if not isinstance(data, dict) or len(data) != 1:
        raise ConfigError(f"{source}: a config has exactly one top-level key, the algorithm "
                          f"({' or '.join(ALGORITHMS)}); got {list(data) if isinstance(data, dict) else data!r}")
    (algo, body), = data.items()
    if not isinstance(body, dict):
        raise ConfigError(f"{source}: {algo}: expected a mapping of settings, got {body!r}")
    learner = body.get("learner", "sb3")
    if learner not in LEARNERS:
        raise ConfigError(f"{source}: {algo}: learner must be one of {LEARNERS}, got {learner!r}")
    known = JAX_ALGORITHMS if learner == "jax" else ALGORITHMS
    if algo not in known:
        raise ConfigError(f"{source}: unknown algorithm {algo!r} for learner {learner}; choose from {', '.join(known)}")

    if learner == "jax":
        from .fast.settings import hyperparameter_keys as jax_keys

        allowed_hp, extra = jax_keys(algo), {}
    else:
        allowed_hp = hyperparameter_keys(algo)
        extra = DDPG_KEYS if algo == "ddpg" else {}
    unknown = [k for k in body if k not in RUN_KEYS and k not in allowed_hp and k not in extra]
    if unknown:
        raise ConfigError(f"{source}: unknown key(s) for {algo}{' (learner jax)' if learner == 'jax' else ''}: "
                          f"{', '.join(map(repr, unknown))}")

    run = {k: copy.deepcopy(v) for k, v in RUN_KEYS.items()}
    hp: dict[str, Any] = {}
    for k, v in body.items():
        if k in RUN_KEYS:
            run[k] = v
        else:
            hp[k] = v
    for k, v in extra.items():
        hp.setdefault(k, v)

    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise ConfigError(f"{source}: {algo}: {msg}")

    need(isinstance(run["env_id"], str) and run["env_id"], "env_id is required (e.g. EWIP-EH-v0)")
    need(isinstance(run["env_kwargs"], dict), f"env_kwargs must be a mapping, got {run['env_kwargs']!r}")
    need(run["n_timesteps"] is not None, "n_timesteps is required")
    for k in ("n_timesteps", "n_envs", "eval_freq", "checkpoint_freq", "torch_threads", "eval_episodes"):
        try:
            run[k] = checks.number(run[k], f"{source}: {algo}: {k}", integer=True, lo=1,
                                   hi=MAX_ROBOTS if k == "n_envs" else None)
        except ValueError as err:
            raise ConfigError(str(err)) from None
    need(run["vec_env"] in ("subproc", "dummy"), f"vec_env must be 'subproc' or 'dummy', got {run['vec_env']!r}")
    need(run["noise_type"] in (None, "normal", "ornstein-uhlenbeck"),
         f"noise_type must be null, 'normal' or 'ornstein-uhlenbeck', got {run['noise_type']!r}")
    try:
        run["noise_std"] = checks.number(run["noise_std"], f"{source}: {algo}: noise_std", lo=0)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    need(isinstance(run["stop_on_success"], bool), "stop_on_success must be true or false")
    sxr = run["start_x_range"]
    if sxr is not None:
        need(isinstance(sxr, (list, tuple)) and len(sxr) == 2 and all(isinstance(v, (int, float)) for v in sxr)
             and sxr[0] <= sxr[1], f"start_x_range must be [lo, hi] with lo <= hi, got {sxr!r}")
        run["start_x_range"] = [float(sxr[0]), float(sxr[1])]
    need(run["backend"] in ("pybullet", "analytic"), f"backend must be 'pybullet' or 'analytic', got {run['backend']!r}")
    need("backend" not in run["env_kwargs"], "choose the backend with the run key 'backend', not env_kwargs")
    try:
        wrappers = check_wrapper_specs(run["wrappers"], "wrappers")
    except ValueError as err:
        raise ConfigError(f"{source}: {algo}: {err}") from None
    if run["start_x_range"] is not None:
        wrappers.append(("start_states", {"x_range": run["start_x_range"]}))
    run["wrappers"] = [{name: args} for name, args in wrappers]
    norm = run["normalize"]
    if norm is True:
        norm = {}
    elif norm is False or norm is None:
        norm = None
    else:
        need(isinstance(norm, dict), f"normalize must be a bool or a mapping, got {norm!r}")
        bad = set(norm) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon"}
        need(not bad, f"unknown normalize key(s): {', '.join(sorted(bad))}")
    if algo in ("ppo", "sac"):
        need(run["noise_type"] is None, f"noise_type is for DDPG/TD3 ({algo.upper()} explores with its own policy)")
    from ..envs import ENV_IDS, JUMP_ENV_ID

    known_envs = sorted(ENV_IDS) + [JUMP_ENV_ID]
    need(run["env_id"] in known_envs, f"env_id must be an E-WIP env, one of {known_envs}; got {run['env_id']!r}")
    need(run["env_id"] != JUMP_ENV_ID or (run["backend"] == "pybullet" and learner == "sb3"),
         f"{JUMP_ENV_ID} runs in PyBullet only (backend: pybullet, learner: sb3): the analytic model cannot jump")
    if learner == "sb3":
        check_sb3_values(algo, hp, f"{source}: {algo}")
    if run["warm_start"] is not None:
        from .warm_start import parse_warm_start

        need(learner == "sb3", "warm_start runs with learner: sb3")
        try:
            run["warm_start"] = parse_warm_start(run["warm_start"], f"{source}: {algo}", run["env_id"], algo)
        except ValueError as err:
            raise ConfigError(str(err)) from None
    if algo == "ppo":
        rollout = int(hp.get("n_steps", 2048)) * int(run["n_envs"]) if isinstance(run["n_envs"], int) else None
        need(rollout is None or int(hp.get("batch_size", 64)) <= rollout,
             f"batch_size {hp.get('batch_size', 64)} is larger than a rollout (n_steps x n_envs = {rollout})")
    if learner == "jax":
        need(run["backend"] == "analytic", "learner: jax trains on the JAX env of the analytic model: set "
                                           "backend: analytic (evaluations still run in PyBullet)")
        from .fast.settings import build_settings

        build_settings(algo, hp, norm, run["noise_type"], run["noise_std"], f"{source}: {algo}", ConfigError)

    # Values that YAML cannot express directly.
    for k in ("buffer_size", "learning_starts", "batch_size", "n_steps", "n_epochs", "gradient_steps"):
        if k in hp and isinstance(hp[k], float) and hp[k].is_integer():
            hp[k] = int(hp[k])
    if isinstance(hp.get("train_freq"), list):
        hp["train_freq"] = tuple(hp["train_freq"])
    if "policy_kwargs" in hp:
        need(isinstance(hp["policy_kwargs"], dict), "policy_kwargs must be a mapping")
        act = hp["policy_kwargs"].get("activation_fn")
        if act is not None:
            need(act in _ACTIVATIONS, f"policy_kwargs.activation_fn must be one of {_ACTIVATIONS}, got {act!r}")

    return TrainConfig(
        algo=algo, env_id=run["env_id"], env_kwargs=dict(run["env_kwargs"]), n_timesteps=run["n_timesteps"],
        n_envs=run["n_envs"], vec_env=run["vec_env"], policy=run["policy"], normalize=norm,
        noise_type=run["noise_type"], noise_std=float(run["noise_std"]), eval_freq=run["eval_freq"],
        checkpoint_freq=run["checkpoint_freq"], stop_on_success=run["stop_on_success"],
        torch_threads=run["torch_threads"], start_x_range=run["start_x_range"], wrappers=run["wrappers"],
        backend=run["backend"], eval_episodes=run["eval_episodes"], learner=learner, warm_start=run["warm_start"], hyperparams=hp, raw={algo: copy.deepcopy(body)}, source=source,
    )


def check_sb3_values(algo: str, hp: dict[str, Any], where: str) -> None:
    """Check the types and ranges of the SB3 settings a config gives (before any run folder exists), so
    that a value SB3 would only reject mid-training (``gamma: "high"``) is refused with the key's name."""
    from .fast.settings import _Checker

    c = _Checker(where, ConfigError)
    for k in ("gamma", "gae_lambda"):
        if k in hp:
            c.number(k, hp[k], 0, 1)
    if "tau" in hp:
        c.number("tau", hp["tau"], 0, 1, lo_open=True)
    for k in ("learning_rate", "learning_rate_actor", "learning_rate_critic"):  # 0: a frozen network (tests)
        if k in hp:
            c.number(k, hp[k], 0)
    for k in ("clip_range", "max_grad_norm"):
        if k in hp:
            c.number(k, hp[k], 0, lo_open=True)
    for k in ("vf_coef", "ent_coef", "target_policy_noise", "target_noise_clip"):
        if k in hp:
            c.number(k, hp[k], 0)
    for k in ("n_steps", "batch_size", "n_epochs", "buffer_size", "policy_delay"):
        if k in hp:
            c.integer(k, hp[k], 1)
    if "learning_starts" in hp:
        c.integer("learning_starts", hp["learning_starts"], 0)
    for k in ("gradient_steps", "sde_sample_freq"):  # -1: SB3's "as many as env steps" / "only at rollout start"
        if k in hp and hp[k] != -1:
            c.integer(k, hp[k], 1)
    for k in ("use_sde", "normalize_advantage", "optimize_memory_usage"):
        if k in hp:
            c.boolean(k, hp[k])
    tf = hp.get("train_freq", 1)
    ok = (isinstance(tf, int) and not isinstance(tf, bool) and tf >= 1) or (
        isinstance(tf, (list, tuple)) and len(tf) == 2 and isinstance(tf[0], int) and not isinstance(tf[0], bool)
        and tf[0] >= 1 and tf[1] in ("step", "episode"))
    if not ok:
        c.fail("train_freq", f"must be a positive integer or [n, step|episode], got {tf!r}")
    pk = hp.get("policy_kwargs") or {}
    if isinstance(pk, dict):
        arch = pk.get("net_arch")
        if isinstance(arch, dict):
            for part, v in arch.items():
                if part not in ("pi", "vf", "qf"):
                    c.fail("policy_kwargs.net_arch", f"takes pi, vf (and qf), got {part!r}")
                c.arch(f"policy_kwargs.net_arch.{part}", v)
        elif arch is not None:
            c.arch("policy_kwargs.net_arch", arch)
        if "log_std_init" in pk:
            c.number("policy_kwargs.log_std_init", pk["log_std_init"], -20, 2)


def build_policy_kwargs(policy_kwargs: dict[str, Any] | None) -> dict[str, Any] | None:
    """Turn YAML policy_kwargs into SB3's (activation names into torch classes)."""
    if policy_kwargs is None:
        return None
    import torch.nn as nn

    out = dict(policy_kwargs)
    names = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU,
             "silu": nn.SiLU, "gelu": nn.GELU}
    if "activation_fn" in out:
        out["activation_fn"] = names[out["activation_fn"]]
    return out
