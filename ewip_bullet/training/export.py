"""Export a run's trained model into a shipped policy folder (``policies/<variant>/``).

    python -m ewip_bullet.training.export RUN_DIR policies/VARIANT [--which best_success]
    ewip train export RUN_DIR policies/VARIANT [--which ...]

Writes the chosen model as the data-only format of :mod:`ewip_bullet.controllers.policy`
(``actor.safetensors``, ``policy.onnx``) and ``policy.json``: algorithm, env id/kwargs,
control period, error-history length, the actor, the normalisation statistics, the config,
seed, env steps / episodes / wall-clock at which that model was saved, the run's totals,
its evaluation on the paper trajectory and the git commit.

Both learners save each model as a data-only policy too; it is read back through
:func:`~ewip_bullet.controllers.policy.load_policy`, so a file changed since the run wrote it (its
SHA-256 recorded there) is refused before anything is written, and nothing is unpickled. A model saved
only as SB3 files (a run from before, or a policy folder in the old layout: ``policy.json`` +
``model.zip`` + ``vecnormalize.pkl``, no ``run.json``, converted with its ``policy.json`` kept) is
converted from its pickles only with the opt-in (``trust_pickle``, ``EWIP_TRUST_PICKLE=1``).
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers.policy import (
    META_FILE,
    ActorSpec,
    Normalization,
    load_policy,
    pickle_refused,
    save_policy,
    trusted,
)
from .checkpoint import latest_checkpoint
from .normstats import NORMALIZATION_FILE

#: Models a run saves, in the order tried when the requested one is missing.
CHOICES = ("best_success", "first_success", "best_model", "final_model", "warm_start")
_STATE_KEY = {"best_success": "best_success", "first_success": "first_success", "best_model": "best_eval"}


def export_policy(run_dir: str | Path, dest: str | Path, which: str = "best_success",
                  variant: str | None = None, fallback: bool = False, trust_pickle: bool = False) -> Path:
    """Write model ``which`` of ``run_dir`` as the data-only folder ``dest``; returns ``dest``. Raises
    ``PickleRefusedError`` where only pickles hold the model and ``trust_pickle`` is not given."""
    run_dir, dest = Path(run_dir), Path(dest)
    if not (run_dir / "run.json").exists() and (run_dir / "policy.json").exists() and (run_dir / "model.zip").exists():
        # An old-layout shipped policy folder: convert it, keeping its provenance.
        meta = json.loads((run_dir / "policy.json").read_text())
        if variant:
            meta["variant"] = variant
        return convert_sb3(run_dir, dest, meta, trust_pickle)
    if which not in CHOICES:
        raise ValueError(f"which must be one of {CHOICES}, got {which!r}")
    order = [which] + ([c for c in CHOICES if c != which] if fallback else [])
    chosen = next((c for c in order if (run_dir / c / "model.zip").exists()
                   or (run_dir / c / "policy.json").exists()), None)
    if chosen is None:
        raise FileNotFoundError(f"{run_dir} has no {' / '.join(order)} model")
    run = json.loads((run_dir / "run.json").read_text())
    env = run.get("env", {})
    evaluation: dict[str, Any] | None = run.get(_STATE_KEY.get(chosen, ""), None)
    if evaluation is None and chosen in _STATE_KEY:
        # A run still going (or killed): its latest checkpoint holds the evaluations so far.
        ckpt = latest_checkpoint(run_dir)
        if ckpt is not None:
            evaluation = json.loads((ckpt / "state.json").read_text()).get(_STATE_KEY[chosen])
    warm = run.get("warm_start") if chosen == "warm_start" else None   # the model before PPO's first step
    meta = {
        "variant": variant or dest.name,
        "algo": run["algo"],
        "env_id": run["env_id"],
        "env_kwargs": run.get("env_kwargs", {}),
        "control_dt": env.get("control_dt", run.get("env_kwargs", {}).get("control_dt")),
        "physics_dt": env.get("physics_dt", 1e-3),
        "error_history": env.get("error_history", 0),
        "observation_dim": env.get("observation_dim"),
        "learner": run.get("learner", "sb3"),
        "model": chosen,
        "seed": run["seed"],
        "steps": 0 if warm else evaluation["timesteps"] if evaluation else run.get("num_timesteps"),
        "episodes": 0 if warm else evaluation["episodes"] if evaluation else run.get("episodes"),
        "wall_clock_s": warm["wall_s"] if warm else evaluation["wall_s"] if evaluation else run.get("wall_s"),
        "evaluation": evaluation,
        "run": {"dir": str(run_dir), "config_path": run.get("config_path"), "status": run.get("status"),
                "total_steps": run.get("num_timesteps"), "total_episodes": run.get("episodes"),
                "total_wall_clock_s": run.get("wall_s"), "n_envs": run.get("n_envs")},
        "warm_start": run.get("warm_start"),
        "commit": run.get("git_commit"),
        "config": run.get("config"),
    }
    if (run_dir / chosen / "policy.json").exists():  # a data-only actor (both learners save one)
        return copy_policy_folder(run_dir / chosen, dest, meta)
    return convert_sb3(run_dir / chosen, dest, meta, trust_pickle)


def copy_policy_folder(src: str | Path, dest: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``dest`` from the data-only folder ``src`` (a run's saved model) with ``meta`` as its provenance:
    ``src`` is loaded as any policy folder (its recorded hashes checked, torch and ONNX compared), then its
    actor and normalisation are written again, so ``policy.json`` describes them."""
    src = Path(src)
    ctrl = load_policy(src)
    spec = ActorSpec.from_dict(json.loads((src / META_FILE).read_text())["actor"])
    meta = {**meta, "normalize": ctrl.normalization is not None}
    return save_policy(dest, spec, ctrl.policy.net.state_dict(), ctrl.normalization, meta)


def convert_sb3(src: str | Path, dest: str | Path, meta: dict[str, Any], trust_pickle: bool = False) -> Path:
    """Write the data-only folder ``dest`` from the SB3 ``src/model.zip`` (+ its normalisation statistics:
    ``normalization.json``, else an older run's ``vecnormalize.pkl``).

    ``model.zip`` holds cloudpickled entries: it is loaded only when trusted (``trust_pickle`` or
    ``EWIP_TRUST_PICKLE=1``), else ``PickleRefusedError``. ``meta`` (algorithm first) goes into
    ``policy.json`` with the actor and normalisation entries added. Stale SB3 files in ``dest`` are removed
    so the folder stays data only."""
    import stable_baselines3


    src, dest = Path(src), Path(dest)
    if not trusted(trust_pickle):
        raise pickle_refused(src / "model.zip", " (the model holds no data-only actor to export instead)")
    cls = getattr(stable_baselines3, str(meta["algo"]).upper(), None)
    if cls is None:
        raise ValueError(f"unknown algorithm {meta['algo']!r}")
    model = cls.load(src / "model.zip", device="cpu", print_system_info=False)
    spec, state_dict = sb3_actor(model)
    norm = None
    if (src / NORMALIZATION_FILE).exists():
        data = json.loads((src / NORMALIZATION_FILE).read_text())
        if data.get("norm_obs"):
            norm = Normalization(np.asarray(data["obs_rms"]["mean"], dtype=np.float64),
                                 np.asarray(data["obs_rms"]["var"], dtype=np.float64),
                                 float(data["clip_obs"]), float(data["epsilon"]))
    elif (src / "vecnormalize.pkl").exists():
        with open(src / "vecnormalize.pkl", "rb") as f:
            stats = pickle.load(f)
        if getattr(stats, "norm_obs", True):
            norm = Normalization(np.asarray(stats.obs_rms.mean, dtype=np.float64),
                                 np.asarray(stats.obs_rms.var, dtype=np.float64),
                                 float(stats.clip_obs), float(stats.epsilon))
    out = save_policy(dest, spec, state_dict, norm, meta)
    if src.resolve() != dest.resolve():
        for name in ("model.zip", "vecnormalize.pkl"):
            (dest / name).unlink(missing_ok=True)
    return out


def sb3_actor(model: Any) -> tuple[ActorSpec, dict[str, Any]]:
    """The deterministic actor of an SB3 DDPG/TD3, SAC or PPO/A2C model as ``(spec, state_dict)`` for
    :func:`~ewip_bullet.controllers.policy.build_actor`.

    DDPG/TD3: ``actor.mu`` = Linear/act/…/Linear/Tanh. SAC: ``actor.latent_pi`` then ``actor.mu``, squashed by
    tanh (the squashed Gaussian's mode, SB3's deterministic action). PPO/A2C: ``mlp_extractor.policy_net`` then
    ``action_net``: the Gaussian mean (also with gSDE), which SB3's ``predict`` clips to [-1, 1]."""
    from torch import nn

    policy = model.policy
    # TD3Policy keeps its extractor on the actor; ActorCriticPolicy on itself.
    extractor = getattr(policy, "features_extractor", None) or getattr(getattr(policy, "actor", None),
                                                                       "features_extractor", None)
    if type(extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"only MLP policies on a flat observation are supported, got {type(extractor).__name__}")
    if hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):
        mods, output = list(policy.actor.latent_pi) + [policy.actor.mu], "tanh"
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        mods = list(policy.actor.mu)
        if not isinstance(mods[-1], nn.Tanh):
            raise ValueError("a DDPG/TD3 actor ending in Tanh was expected")
        mods, output = mods[:-1], "tanh"
    elif hasattr(policy, "mlp_extractor") and hasattr(policy, "action_net"):
        if getattr(policy, "squash_output", False):
            raise ValueError("squashed (gSDE squash_output) PPO policies are not supported")
        mods, output = list(policy.mlp_extractor.policy_net) + [policy.action_net], "clip"
    else:
        raise ValueError(f"unsupported SB3 policy {type(policy).__name__}")
    linears = [m for m in mods if isinstance(m, nn.Linear)]
    acts = {type(m) for m in mods if not isinstance(m, nn.Linear)}
    names = {nn.ReLU: "relu", nn.Tanh: "tanh"}
    if len(acts) > 1 or not acts.issubset(names) or len(mods) != 2 * len(linears) - 1:
        raise ValueError(f"unsupported actor layers: {[type(m).__name__ for m in mods]}")
    activation = names[acts.pop()] if acts else "relu"
    spec = ActorSpec(tuple([linears[0].in_features] + [m.out_features for m in linears]), activation, output)
    state_dict = {}
    for i, lin in enumerate(linears):
        state_dict[f"{2 * i}.weight"] = lin.weight.detach().clone()
        state_dict[f"{2 * i}.bias"] = lin.bias.detach().clone()
    return spec, state_dict
