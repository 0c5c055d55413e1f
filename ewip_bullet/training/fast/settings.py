"""A training config's settings for the jitted learner (``learner: jax``), checked for names,
types and values before anything is built.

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

from ... import checks
from ...limits import MAX_LAYER_UNITS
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


class _Checker:
    def __init__(self, where: str, error: type[Exception]) -> None:
        self.where, self.error = where, error

    def fail(self, key: str, msg: str):
        raise self.error(f"{self.where}: {key}: {msg}")

    def number(self, key: str, v: Any, lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> float:
        try:
            return checks.number(v, f"{self.where}: {key}", lo=lo, hi=hi, lo_open=lo_open)
        except ValueError as err:
            raise self.error(str(err)) from None

    def integer(self, key: str, v: Any, lo: int = 1) -> int:
        try:
            return checks.number(v, f"{self.where}: {key}", integer=True, lo=lo)
        except ValueError as err:
            raise self.error(str(err)) from None

    def boolean(self, key: str, v: Any) -> bool:
        if not isinstance(v, bool):
            self.fail(key, f"must be true or false, got {v!r}")
        return v

    def arch(self, key: str, v: Any) -> tuple[int, ...]:
        if not isinstance(v, (list, tuple)) or not v or not all(
                isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in v):
            self.fail(key, f"must be a non-empty list of positive layer sizes, got {v!r}")
        if max(v) > MAX_LAYER_UNITS:
            self.fail(key, f"a layer of {max(v)} units is over the limit of {MAX_LAYER_UNITS}")
        return tuple(int(n) for n in v)


def build_settings(algo: str, hp: dict[str, Any], normalize: dict[str, Any] | None, noise_type: str | None,
                   noise_std: float, where: str, error: type[Exception] = ValueError):
    """The learner settings of a parsed config (``TrainConfig``'s pieces); raises ``error`` naming the key."""
    c = _Checker(where, error)
    if algo not in ALGORITHMS:
        raise error(f"{where}: learner jax trains {', '.join(ALGORITHMS)}, not {algo!r}")
    unknown = set(hp) - hyperparameter_keys(algo)
    if unknown:
        raise error(f"{where}: key(s) {sorted(unknown)} are not settings of the jax learner's {algo} "
                    f"(it takes {sorted(hyperparameter_keys(algo))})")
    norm = dict(normalize or {})
    out: dict[str, Any] = {}
    if normalize is not None:
        out["norm_obs"] = c.boolean("normalize.norm_obs", norm.get("norm_obs", True))
        out["norm_reward"] = c.boolean("normalize.norm_reward", norm.get("norm_reward", True))
        out["clip_obs"] = c.number("normalize.clip_obs", norm.get("clip_obs", 10.0), 0, lo_open=True)
        out["clip_reward"] = c.number("normalize.clip_reward", norm.get("clip_reward", 10.0), 0, lo_open=True)
        out["norm_epsilon"] = c.number("normalize.epsilon", norm.get("epsilon", 1e-8), 0, lo_open=True)
    pk = hp.get("policy_kwargs") or {}
    if not isinstance(pk, dict):
        c.fail("policy_kwargs", f"must be a mapping, got {pk!r}")
    if "gamma" in hp:
        out["gamma"] = c.number("gamma", hp["gamma"], 0, 1)
    for k in ("learning_rate", "learning_rate_actor", "learning_rate_critic"):
        if k in hp:
            out[k] = c.number(k, hp[k], 0)
    if "batch_size" in hp:
        out["batch_size"] = c.integer("batch_size", hp["batch_size"])

    if algo == "ppo":
        unknown = set(pk) - {"net_arch", "activation_fn", "log_std_init"}
        if unknown:
            c.fail("policy_kwargs", f"unknown key(s) {sorted(unknown)} for the jax learner's PPO")
        if hp.get("use_sde", False) is not False:
            c.fail("use_sde", "gSDE is not implemented by the jax learner: set use_sde: false (plain Gaussian "
                              "exploration with log_std_init)")
        for k in ("n_steps", "n_epochs"):
            if k in hp:
                out[k] = c.integer(k, hp[k])
        for k, lo, hi in (("gae_lambda", 0, 1), ("clip_range", 0, None), ("ent_coef", 0, None), ("vf_coef", 0, None),
                          ("max_grad_norm", 0, None)):
            if k in hp:
                out[k] = c.number(k, hp[k], lo, hi, lo_open=k in ("clip_range", "max_grad_norm"))
        if "normalize_advantage" in hp:
            out["normalize_advantage"] = c.boolean("normalize_advantage", hp["normalize_advantage"])
        arch = pk.get("net_arch", {"pi": [64, 64], "vf": [64, 64]})
        if isinstance(arch, dict):
            if set(arch) - {"pi", "vf"}:
                c.fail("policy_kwargs.net_arch", f"takes pi and vf, got {sorted(arch)}")
            out["pi_arch"] = c.arch("policy_kwargs.net_arch.pi", arch.get("pi", [64, 64]))
            out["vf_arch"] = c.arch("policy_kwargs.net_arch.vf", arch.get("vf", [64, 64]))
        else:
            out["pi_arch"] = out["vf_arch"] = c.arch("policy_kwargs.net_arch", arch)
        act = pk.get("activation_fn", "tanh")
        if act not in ("tanh", "relu"):
            c.fail("policy_kwargs.activation_fn", f"the jax learner's PPO takes tanh or relu, got {act!r}")
        out["activation"] = act
        if "log_std_init" in pk:
            out["log_std_init"] = c.number("policy_kwargs.log_std_init", pk["log_std_init"], -20, 2)
        return PPOSettings(**out)

    out["algo"] = algo
    if algo == "sac":
        if "learning_rate_actor" in out or "learning_rate_critic" in out:
            c.fail("learning_rate_actor", "SAC takes one learning_rate")
    elif "learning_rate" in out:  # one rate for both
        out.setdefault("learning_rate_actor", out["learning_rate"])
        out.setdefault("learning_rate_critic", out["learning_rate"])
    for k, lo in (("buffer_size", 1), ("learning_starts", 0), ("gradient_steps", 1), ("policy_delay", 1)):
        if k in hp:
            out[k] = c.integer(k, hp[k], lo)
    if "tau" in hp:
        out["tau"] = c.number("tau", hp["tau"], 0, 1, lo_open=True)
    for k in ("target_policy_noise", "target_noise_clip"):
        if k in hp:
            out[k] = c.number(k, hp[k], 0)
    tf = hp.get("train_freq", 1)
    if tf not in (1, [1, "step"], (1, "step")):
        c.fail("train_freq", f"the jax learner updates after every vector step (train_freq: 1), got {tf!r}")
    if algo == "td3":
        out.setdefault("policy_delay", 2)
        out.setdefault("target_policy_noise", 0.2)
    elif algo == "ddpg" and (out.get("policy_delay", 1) != 1 or out.get("target_policy_noise", 0.0) != 0.0):
        c.fail("policy_delay", "DDPG has no policy delay or target smoothing (that is td3)")
    ent = hp.get("ent_coef", "auto")
    if algo == "sac":
        if isinstance(ent, str) and (ent == "auto" or ent.startswith("auto_")):
            try:
                init = 1.0 if ent == "auto" else float(ent[5:])
            except ValueError:
                c.fail("ent_coef", f"must be 'auto' or 'auto_<initial value>', got {ent!r}")
            out["ent_coef_init"] = c.number("ent_coef", init, 0, lo_open=True)
        else:
            c.fail("ent_coef", f"the jax learner's SAC learns its entropy coefficient: 'auto' or 'auto_<init>', got {ent!r}")
    elif "ent_coef" in hp:
        c.fail("ent_coef", f"is a SAC setting, not {algo}'s")
    unknown = set(pk) - {"net_arch", "log_std_init"}
    if unknown:
        c.fail("policy_kwargs", f"unknown key(s) {sorted(unknown)} for the jax learner's {algo}")
    if "net_arch" in pk:
        out["net_arch"] = c.arch("policy_kwargs.net_arch", pk["net_arch"])
    if "log_std_init" in pk:
        if algo != "sac":
            c.fail("policy_kwargs.log_std_init", f"is for SAC (and PPO); {algo} explores with noise_std")
        out["log_std_init"] = c.number("policy_kwargs.log_std_init", pk["log_std_init"], -20, 2)
    if algo == "sac":
        if noise_type is not None:
            c.fail("noise_type", "SAC explores with its own policy; leave noise_type null")
    else:
        if noise_type not in (None, "normal", "ornstein-uhlenbeck"):
            c.fail("noise_type", f"the jax learner's {algo} takes normal, ornstein-uhlenbeck or null, got {noise_type!r}")
        out["noise_std"] = 0.0 if noise_type is None else c.number("noise_std", noise_std, 0)
        out["noise_type"] = noise_type or "normal"
    return OffPolicySettings(**out)


def make_learner(algo: str, env, settings):
    """The learner object for ``settings`` on ``env``."""
    if algo == "ppo":
        from .ppo import PPO

        return PPO(env, settings)
    from .offpolicy import OffPolicy

    return OffPolicy(env, settings)
