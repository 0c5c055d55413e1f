"""A warm start for PPO: behaviour cloning of a scripted expert, then DAgger, into the SB3 policy.

A config's ``warm_start:`` section (:class:`WarmStart`) makes ``ewip train`` do this before PPO learns:

1. **behaviour cloning**: ``episodes`` episodes of the expert in the training env (its wrappers too:
   randomized steps), each a seed of its own; the policy network's deterministic action (the Gaussian
   mean) is fitted to the expert's normalised action by weighted least squares, samples of the jump
   (the expert's push and tuck phases) weighted ``jump_weight``;
2. **DAgger**: ``dagger_iterations`` rounds of ``dagger_episodes`` episodes in which the learner acts
   (the expert instead with probability ``beta ** i`` in round ``i``, each step), the expert running
   in shadow along the same episode and labelling every visited state; the policy is refitted on all
   the data gathered so far;
3. the **observation statistics** of the ``VecNormalize`` are those of the expert's data (computed once,
   before the first fit, and kept), the policy's **log std** is set to ``log_std``, and with
   ``value_epochs`` the **critic** is fitted to the normalised discounted returns of the learner's
   episodes (the reward normaliser's return statistics set from them), so that PPO's first advantages
   are not those of a random critic. With ``freeze_normalization`` the ``VecNormalize`` statistics (of
   the observations and of the returns) stay as set here while PPO fine-tunes (``venv.training`` off), so
   that the inputs the cloned network was fitted on do not drift.

The expert is a scripted controller of the project: ``jump``, the LQR + scripted jump of
:class:`~ewip_bullet.controllers.jump.JumpController` for ``EWIP-Jump-v0`` (its timing arguments in
``expert_kwargs``); it is built per episode with the episode's step (``edge_x``).

What this trains is **not** model-free PPO from scratch: the policy starts as an imitation of the
model-based controller, and PPO only fine-tunes it.
"""

from __future__ import annotations

import csv
import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import schema

__all__ = ["WarmStart", "EXPERTS", "parse_warm_start", "warm_start_ppo", "collect", "fit_actor", "actor_mean"]

#: The experts a warm start can imitate: name -> the env ids it is made for.
EXPERTS = {"jump": ("EWIP-Jump-v0",)}
#: JumpController's timing arguments that ``expert_kwargs`` may set.
_JUMP_KWARGS = ("trigger_distance", "trigger_lead", "push_time", "tuck_time", "crouch_distance")
#: Expert phases weighted ``jump_weight`` in the loss.
_JUMP_PHASES = ("push", "tuck")


@dataclass(frozen=True)
class WarmStart:
    """A config's ``warm_start:`` section (the module docstring)."""

    expert: str = dataclasses.field(default="jump", metadata={"choices": tuple(EXPERTS)})
    expert_kwargs: dict[str, float] = dataclasses.field(default_factory=dict)
    episodes: int = dataclasses.field(default=16, metadata={"lo": 1})
    dagger_iterations: int = dataclasses.field(default=4, metadata={"lo": 0})
    dagger_episodes: int = dataclasses.field(default=8, metadata={"lo": 1})
    beta: float = dataclasses.field(default=0.5, metadata={"lo": 0.0, "hi": 1.0})
    epochs: int = dataclasses.field(default=30, metadata={"lo": 1})
    batch_size: int = dataclasses.field(default=256, metadata={"lo": 1})
    learning_rate: float = dataclasses.field(default=1e-3, metadata={"lo": 0.0, "lo_open": True})
    jump_weight: float = dataclasses.field(default=5.0, metadata={"lo": 0.0})
    log_std: float | None = dataclasses.field(default=-2.0, metadata={"lo": -20.0, "hi": 2.0})
    value_epochs: int = dataclasses.field(default=10, metadata={"lo": 0})
    var_floor: float = dataclasses.field(default=1e-4, metadata={"lo": 0.0})
    freeze_normalization: bool = False

    def __post_init__(self) -> None:
        bad = [k for k in self.expert_kwargs if k not in _JUMP_KWARGS]
        if bad:
            raise ValueError(f"warm_start.expert_kwargs: unknown key(s) {bad} for expert {self.expert!r}; "
                             f"choose from {list(_JUMP_KWARGS)}")


def parse_warm_start(spec: Any, where: str, env_id: str, algo: str) -> WarmStart | None:
    """The ``warm_start:`` section as a :class:`WarmStart` (``None`` for none); a ``ValueError`` naming
    ``where`` and the key for an unknown key or a wrong value."""
    if spec is None:
        return None
    if not isinstance(spec, dict):
        raise ValueError(f"{where}: warm_start must be a mapping, got {spec!r}")
    ws = schema.parse_dataclass(WarmStart, spec, f"{where}: warm_start")
    if algo != "ppo":
        raise ValueError(f"{where}: warm_start is for ppo (it fits the Gaussian policy's mean), not {algo}")
    if env_id not in EXPERTS[ws.expert]:
        raise ValueError(f"{where}: warm_start.expert {ws.expert!r} is made for {list(EXPERTS[ws.expert])}, "
                         f"not {env_id!r}")
    return ws


# ----------------------------------------------------------------------------- data

def _expert(ws: WarmStart, u) -> Any:
    from ..controllers.jump import JumpController   # the controllers load the MPC's solvers (seconds)

    return JumpController(trajectory=u.trajectory, params=u.params, control_dt=u.control_dt,
                          edge_x=u.terrain.edge_x, **ws.expert_kwargs)


def collect(env, ws: WarmStart, seed: int, learner: Callable[[np.ndarray], np.ndarray] | None = None,
            beta: float = 1.0, rng: np.random.Generator | None = None) -> dict[str, Any]:
    """One episode of ``env`` from ``env.reset(seed=seed)``: the expert acts (``learner`` None), or the
    learner with the expert instead with probability ``beta`` each step; the expert labels every step.
    Returns the raw observations, the expert's normalised actions, the jump mask, the rewards and
    ``is_success``."""
    u = env.unwrapped
    scale = np.asarray(u.action_scale, dtype=float)
    obs, info = env.reset(seed=int(seed))
    expert = _expert(ws, u)
    expert.reset()
    rng = rng or np.random.default_rng(seed)
    out_obs, labels, jump, rewards = [], [], [], []
    k = 0
    while True:
        a_exp = np.clip(np.asarray(expert.act(np.asarray(info["state"], dtype=float), k * u.control_dt)) / scale,
                        -1.0, 1.0)
        out_obs.append(np.asarray(obs, dtype=np.float32))
        labels.append(a_exp.astype(np.float32))
        jump.append(expert.phase in _JUMP_PHASES)
        if learner is None or rng.random() < beta:
            a = a_exp
        else:
            a = np.clip(np.asarray(learner(obs), dtype=float).ravel(), -1.0, 1.0)
        obs, r, terminated, truncated, info = env.step(a.astype(np.float32))
        rewards.append(float(r))
        k += 1
        if terminated or truncated:
            break
    return {"obs": np.asarray(out_obs), "act": np.asarray(labels), "jump": np.asarray(jump),
            "reward": np.asarray(rewards), "terminated": bool(terminated),
            "success": bool(info.get("is_success", False))}


def _normalizer(obs: np.ndarray, venv, var_floor: float):
    """``(mean, var, f)``: the data's statistics and the VecNormalize map they give (identity without one)."""
    from stable_baselines3.common.vec_env import VecNormalize   # SB3 loads torch: only an SB3 run needs it

    if not (isinstance(venv, VecNormalize) and venv.norm_obs):
        return None, None, lambda o: np.asarray(o, dtype=np.float32)
    mean = obs.mean(axis=0).astype(np.float64)
    var = np.maximum(obs.var(axis=0).astype(np.float64), var_floor)
    clip, eps = float(venv.clip_obs), float(venv.epsilon)

    def f(o):
        return np.clip((np.asarray(o, dtype=np.float64) - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)

    return mean, var, f


# ----------------------------------------------------------------------------- fitting

def actor_mean(policy, x):
    """An SB3 actor-critic policy's mean action (before any squashing) for observations ``x``, with gradients:
    what the warm start fits to the demonstrations."""
    latent = policy.mlp_extractor.forward_actor(policy.extract_features(x, policy.pi_features_extractor))
    return policy.action_net(latent)


def _values(policy, x):
    latent = policy.mlp_extractor.forward_critic(policy.extract_features(x, policy.vf_features_extractor))
    return policy.value_net(latent).squeeze(-1)


def fit_actor(policy, obs: np.ndarray, act: np.ndarray, weight: np.ndarray, ws: WarmStart,
              rng: np.random.Generator) -> float:
    """Weighted least squares of the policy's mean on the (normalised) ``obs`` -> ``act``; returns the
    last epoch's mean loss."""
    import torch   # torch: heavy, only an SB3 run needs it

    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=ws.learning_rate)
    x, y, w = (torch.as_tensor(a, dtype=torch.float32) for a in (obs, act, weight))
    n = len(x)
    loss_sum = 0.0
    for _ in range(ws.epochs):
        order = torch.as_tensor(rng.permutation(n))
        loss_sum, count = 0.0, 0
        for i in range(0, n, ws.batch_size):
            idx = order[i:i + ws.batch_size]
            err = ((actor_mean(policy, x[idx]) - y[idx]) ** 2).sum(-1)
            loss = (w[idx] * err).sum() / w[idx].sum()
            opt.zero_grad()
            loss.backward()
            opt.step()
            loss_sum += loss.item() * len(idx)
            count += len(idx)
        loss_sum /= count
    return loss_sum


def _fit_values(policy, obs: np.ndarray, target: np.ndarray, epochs: int, ws: WarmStart,
                rng: np.random.Generator) -> float:
    import torch   # torch: heavy, only an SB3 run needs it

    params = list(policy.mlp_extractor.value_net.parameters()) + list(policy.value_net.parameters())
    opt = torch.optim.Adam(params, lr=ws.learning_rate)
    x, y = torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(target, dtype=torch.float32)
    loss_mean = float("nan")
    for _ in range(epochs):
        order = torch.as_tensor(rng.permutation(len(x)))
        total = 0.0
        for i in range(0, len(x), ws.batch_size):
            idx = order[i:i + ws.batch_size]
            loss = ((_values(policy, x[idx]) - y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        loss_mean = total / len(x)
    return loss_mean


def _discounted(rewards: np.ndarray, gamma: float) -> np.ndarray:
    out = np.empty_like(rewards, dtype=np.float64)
    g = 0.0
    for i in range(len(rewards) - 1, -1, -1):
        g = rewards[i] + gamma * g
        out[i] = g
    return out


# ----------------------------------------------------------------------------- the warm start

WARM_START_FIELDS = ("round", "beta", "episodes", "samples", "success_rate", "loss", "wall_s")


def warm_start_ppo(model, venv, ws: WarmStart, env_fn: Callable[[], Any], seed: int, out: Path | None = None,
                   gamma: float = 0.99, verbose: int = 1) -> dict[str, Any]:
    """Warm-start the SB3 PPO ``model`` (and its ``VecNormalize`` ``venv``) by behaviour cloning and DAgger
    of ``ws.expert`` in envs made by ``env_fn`` (the module docstring). Writes ``warm_start.csv`` (one row per
    round) into ``out``; returns a summary (rounds, samples, wall-clock)."""
    import torch   # torch: heavy, only an SB3 run needs it

    t0 = time.monotonic()
    policy = model.policy
    rng = np.random.default_rng([int(seed), 7])
    env = env_fn()
    rows: list[dict[str, Any]] = []
    episodes: list[dict[str, Any]] = []
    try:
        def seeds(n):
            return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]

        episodes += [collect(env, ws, s) for s in seeds(ws.episodes)]
        data_obs = np.concatenate([e["obs"] for e in episodes])
        mean, var, norm = _normalizer(data_obs, venv, ws.var_floor)

        def dataset():
            o = np.concatenate([e["obs"] for e in episodes])
            a = np.concatenate([e["act"] for e in episodes])
            w = np.where(np.concatenate([e["jump"] for e in episodes]), ws.jump_weight, 1.0)
            return norm(o), a, w

        def learner(o):
            with torch.no_grad():
                return actor_mean(policy, torch.as_tensor(norm(o)[None])).numpy()[0]

        policy.set_training_mode(False)
        loss = fit_actor(policy, *dataset(), ws, rng)
        rows.append({"round": 0, "beta": 1.0, "episodes": len(episodes), "samples": int(sum(len(e["obs"]) for e in episodes)),
                     "success_rate": float(np.mean([e["success"] for e in episodes])), "loss": loss,
                     "wall_s": round(time.monotonic() - t0, 1)})
        if verbose:
            print(f"[warm start] behaviour cloning: {rows[-1]}", flush=True)
        learner_eps: list[dict[str, Any]] = []
        for i in range(1, ws.dagger_iterations + 1):
            beta = ws.beta ** i
            new = [collect(env, ws, s, learner, beta, rng) for s in seeds(ws.dagger_episodes)]
            episodes += new
            learner_eps += new
            loss = fit_actor(policy, *dataset(), ws, rng)
            rows.append({"round": i, "beta": beta, "episodes": len(new), "samples": int(sum(len(e["obs"]) for e in episodes)),
                         "success_rate": float(np.mean([e["success"] for e in new])), "loss": loss,
                         "wall_s": round(time.monotonic() - t0, 1)})
            if verbose:
                print(f"[warm start] DAgger round {i}: {rows[-1]}", flush=True)
    finally:
        env.close()

    _hand_over(policy, venv, ws, mean, var)
    value_loss = _fit_critic(policy, venv, ws, learner_eps or episodes, norm, gamma, rng) \
        if ws.value_epochs > 0 else None
    if out is not None:
        _write_rounds(Path(out), rows)
    summary = {"expert": ws.expert, "rounds": rows, "samples": rows[-1]["samples"], "value_loss": value_loss,
               "wall_s": round(time.monotonic() - t0, 1), "settings": dataclasses.asdict(ws)}
    if verbose:
        print(f"[warm start] done in {summary['wall_s']:.0f} s, {summary['samples']} samples", flush=True)
    return summary


def _hand_over(policy, venv, ws: WarmStart, mean, var) -> None:
    """What PPO starts from besides the cloned actor: the data's observation statistics in its ``VecNormalize``
    (counted as 1e6 samples, so that PPO's first batches do not wash them out), the exploration's ``log_std``,
    and the statistics frozen where asked."""
    import torch   # torch: heavy, only an SB3 run needs it
    from stable_baselines3.common.vec_env import VecNormalize   # SB3 loads torch: only an SB3 run needs it

    if isinstance(venv, VecNormalize) and venv.norm_obs and mean is not None:
        venv.obs_rms.mean = mean.copy()
        venv.obs_rms.var = var.copy()
        venv.obs_rms.count = 1e6
    if ws.log_std is not None and hasattr(policy, "log_std"):
        with torch.no_grad():
            policy.log_std.fill_(ws.log_std)
    if ws.freeze_normalization and isinstance(venv, VecNormalize):
        venv.training = False


def _fit_critic(policy, venv, ws: WarmStart, source: list[dict[str, Any]], norm, gamma: float, rng) -> float:
    """Fit the critic to the discounted returns of ``source`` (the learner's episodes when DAgger ran, as PPO
    will see them), scaled as ``VecNormalize`` will scale PPO's rewards; returns the last loss."""
    from stable_baselines3.common.vec_env import VecNormalize   # SB3 loads torch: only an SB3 run needs it

    returns = [_discounted(e["reward"], gamma) for e in source]
    scale = 1.0
    if isinstance(venv, VecNormalize) and venv.norm_reward:
        all_r = np.concatenate(returns)
        venv.ret_rms.mean = np.float64(0.0)
        venv.ret_rms.var = np.float64(np.var(all_r))
        venv.ret_rms.count = float(len(all_r))
        scale = 1.0 / np.sqrt(venv.ret_rms.var + venv.epsilon)
    target = np.concatenate(returns) * scale
    return _fit_values(policy, norm(np.concatenate([e["obs"] for e in source])), target, ws.value_epochs, ws, rng)


def _write_rounds(out: Path, rows: list[dict[str, Any]]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "warm_start.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=WARM_START_FIELDS)
        w.writeheader()
        w.writerows(rows)
