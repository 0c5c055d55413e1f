"""A training config's settings for the jitted learner (``learner: jax``): which keys it takes and how,
as the learner's settings dataclasses. Their types and bounds are checked once, for both learners, by
:func:`ewip_bullet.training.config.parse_config` (:data:`~ewip_bullet.training.config.SETTING_BOUNDS`).

The keys are SB3's, so a config moves between the learners by its ``learner:`` line:

====================  =====================================================================
algorithm             keys (SB3's meaning)
====================  =====================================================================
``ppo``               learning_rate, n_steps, batch_size, n_epochs, gamma, gae_lambda, clip_range,
                      ent_coef, vf_coef, max_grad_norm, normalize_advantage, use_sde (false only),
                      policy_kwargs: net_arch ({pi, vf} or a list), activation_fn, log_std_init
``ddpg`` ``td3``      learning_rate_actor, learning_rate_critic (DDPG/TD3; or learning_rate for both),
``sac``               buffer_size, learning_starts, batch_size, tau, gamma, train_freq (1 only),
                      gradient_steps, policy_delay, target_policy_noise, target_noise_clip,
                      ent_coef ("auto" / "auto_<init>", SAC), policy_kwargs: net_arch (a list),
                      log_std_init (SAC)
====================  =====================================================================

and the run keys ``normalize`` (norm_obs, norm_reward, clip_obs, clip_reward, epsilon; its gamma is
the learner's), ``noise_type`` (``normal``, ``ornstein-uhlenbeck`` or null) and ``noise_std`` for DDPG/TD3.
"""

from __future__ import annotations

from typing import Any

from ... import schema
from .offpolicy import OffPolicySettings
from .ppo import PPOSettings

ALGORITHMS = ("ddpg", "td3", "sac", "ppo")

_PPO_KEYS = {"learning_rate", "n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef",
             "vf_coef", "max_grad_norm", "normalize_advantage", "use_sde", "sde_sample_freq", "policy_kwargs"}
_OFF_KEYS = {"learning_rate", "learning_rate_actor", "learning_rate_critic", "buffer_size", "learning_starts",
             "batch_size", "tau", "gamma", "train_freq", "gradient_steps", "policy_delay", "target_policy_noise",
             "target_noise_clip", "ent_coef", "policy_kwargs"}


def hyperparameter_keys(algo: str) -> set[str]:
    """The learner keys a ``learner: jax`` config may set for ``algo``."""
    return set(_PPO_KEYS if algo == "ppo" else _OFF_KEYS)


def build_settings(algo: str, hp: dict[str, Any], normalize: dict[str, Any] | None, noise_type: str | None,
                   noise_std: float, where: str, error: type[Exception] = ValueError):
    """The learner settings of a parsed config (``TrainConfig``'s pieces, whose values
    :func:`~ewip_bullet.training.config.parse_config` has checked against their types and bounds); raises
    ``error`` naming the key for a setting this learner does not take, or takes otherwise."""
    if algo not in ALGORITHMS:
        raise error(f"{where}: learner jax trains {', '.join(ALGORITHMS)}, not {algo!r}")
    unknown = set(hp) - hyperparameter_keys(algo)
    if unknown:
        raise error(f"{where}: key(s) {sorted(unknown)} are not settings of the jax learner's {algo} "
                    f"(it takes {sorted(hyperparameter_keys(algo))})")
    try:
        out = _common(hp, normalize)
        return _ppo(hp, out, where) if algo == "ppo" else _off_policy(algo, hp, out, noise_type, noise_std, where)
    except ValueError as err:
        if isinstance(err, error):
            raise
        raise error(str(err)) from None


def _common(hp: dict[str, Any], normalize: dict[str, Any] | None) -> dict[str, Any]:
    """The normaliser's settings and those both kinds of learner share, as the settings' types."""
    norm = dict(normalize or {})
    out: dict[str, Any] = {}
    if normalize is not None:
        out["norm_obs"] = bool(norm.get("norm_obs", True))
        out["norm_reward"] = bool(norm.get("norm_reward", True))
        out["clip_obs"] = float(norm.get("clip_obs", 10.0))
        out["clip_reward"] = float(norm.get("clip_reward", 10.0))
        out["norm_epsilon"] = float(norm.get("epsilon", 1e-8))
    for k in ("gamma", "learning_rate", "learning_rate_actor", "learning_rate_critic"):
        if k in hp:
            out[k] = float(hp[k])
    if "batch_size" in hp:
        out["batch_size"] = int(hp["batch_size"])
    return out


def _fail(where: str, key: str, msg: str):
    raise ValueError(f"{where}: {key}: {msg}")


def _ppo(hp: dict[str, Any], out: dict[str, Any], where: str) -> PPOSettings:
    pk = hp.get("policy_kwargs") or {}
    unknown = set(pk) - {"net_arch", "activation_fn", "log_std_init"}
    if unknown:
        _fail(where, "policy_kwargs", f"unknown key(s) {sorted(unknown)} for the jax learner's PPO")
    if hp.get("use_sde", False) is not False:
        _fail(where, "use_sde", "gSDE is not implemented by the jax learner: set use_sde: false (plain Gaussian "
                                "exploration with log_std_init)")
    for k in ("n_steps", "n_epochs"):
        if k in hp:
            out[k] = int(hp[k])
    for k in ("gae_lambda", "clip_range", "ent_coef", "vf_coef", "max_grad_norm"):
        if k in hp:
            out[k] = float(hp[k])
    if "normalize_advantage" in hp:
        out["normalize_advantage"] = bool(hp["normalize_advantage"])
    arch = pk.get("net_arch", {"pi": [64, 64], "vf": [64, 64]})
    if isinstance(arch, dict):
        if set(arch) - {"pi", "vf"}:
            _fail(where, "policy_kwargs.net_arch", f"takes pi and vf, got {sorted(arch)}")
        out["pi_arch"] = schema.layer_sizes(arch.get("pi", [64, 64]), f"{where}: policy_kwargs.net_arch.pi")
        out["vf_arch"] = schema.layer_sizes(arch.get("vf", [64, 64]), f"{where}: policy_kwargs.net_arch.vf")
    else:
        out["pi_arch"] = out["vf_arch"] = schema.layer_sizes(arch, f"{where}: policy_kwargs.net_arch")
    act = pk.get("activation_fn", "tanh")
    if act not in ("tanh", "relu"):
        _fail(where, "policy_kwargs.activation_fn", f"the jax learner's PPO takes tanh or relu, got {act!r}")
    out["activation"] = act
    if "log_std_init" in pk:
        out["log_std_init"] = float(pk["log_std_init"])
    return PPOSettings(**out)


def _off_policy(algo: str, hp: dict[str, Any], out: dict[str, Any], noise_type: str | None, noise_std: float,
                where: str) -> OffPolicySettings:
    pk = hp.get("policy_kwargs") or {}
    out["algo"] = algo
    if algo == "sac":
        if "learning_rate_actor" in out or "learning_rate_critic" in out:
            _fail(where, "learning_rate_actor", "SAC takes one learning_rate")
    elif "learning_rate" in out:  # one rate for both
        out.setdefault("learning_rate_actor", out["learning_rate"])
        out.setdefault("learning_rate_critic", out["learning_rate"])
    for k in ("buffer_size", "learning_starts", "gradient_steps", "policy_delay"):
        if k in hp:
            out[k] = int(hp[k])
    for k in ("tau", "target_policy_noise", "target_noise_clip"):
        if k in hp:
            out[k] = float(hp[k])
    tf = hp.get("train_freq", 1)
    if tf not in (1, [1, "step"], (1, "step")):
        _fail(where, "train_freq", f"the jax learner updates after every vector step (train_freq: 1), got {tf!r}")
    if algo == "td3":
        out.setdefault("policy_delay", 2)
        out.setdefault("target_policy_noise", 0.2)
    elif algo == "ddpg" and (out.get("policy_delay", 1) != 1 or out.get("target_policy_noise", 0.0) != 0.0):
        _fail(where, "policy_delay", "DDPG has no policy delay or target smoothing (that is td3)")
    ent = hp.get("ent_coef", "auto")
    if algo == "sac":
        init = None
        if isinstance(ent, str) and (ent == "auto" or ent.startswith("auto_")):
            try:
                init = 1.0 if ent == "auto" else float(ent[5:])
            except ValueError:
                _fail(where, "ent_coef", f"must be 'auto' or 'auto_<initial value>', got {ent!r}")
        else:
            _fail(where, "ent_coef", f"the jax learner's SAC learns its entropy coefficient: 'auto' or 'auto_<init>', "
                                     f"got {ent!r}")
        out["ent_coef_init"] = schema.number(init, f"{where}: ent_coef", lo=0, lo_open=True)
    elif "ent_coef" in hp:
        _fail(where, "ent_coef", f"is a SAC setting, not {algo}'s")
    unknown = set(pk) - {"net_arch", "log_std_init"}
    if unknown:
        _fail(where, "policy_kwargs", f"unknown key(s) {sorted(unknown)} for the jax learner's {algo}")
    if "net_arch" in pk:
        out["net_arch"] = schema.layer_sizes(pk["net_arch"], f"{where}: policy_kwargs.net_arch")
    if "log_std_init" in pk:
        if algo != "sac":
            _fail(where, "policy_kwargs.log_std_init", f"is for SAC (and PPO); {algo} explores with noise_std")
        out["log_std_init"] = float(pk["log_std_init"])
    if algo == "sac":
        if noise_type is not None:
            _fail(where, "noise_type", "SAC explores with its own policy; leave noise_type null")
    else:
        if noise_type not in (None, "normal", "ornstein-uhlenbeck"):
            _fail(where, "noise_type", f"the jax learner's {algo} takes normal, ornstein-uhlenbeck or null, "
                                       f"got {noise_type!r}")
        out["noise_std"] = 0.0 if noise_type is None else float(noise_std)
        out["noise_type"] = noise_type or "normal"
    return OffPolicySettings(**out)


def make_learner(algo: str, env, settings):
    """The learner object for ``settings`` on ``env``."""
    if algo == "ppo":
        from .ppo import PPO   # the learners load jax

        return PPO(env, settings)
    from .offpolicy import OffPolicy   # the learners load jax

    return OffPolicy(env, settings)
