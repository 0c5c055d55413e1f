"""``ewip train`` with ``learner: jax``: the jitted learner in the run folder of the SB3 path.

The run trains in jitted chunks (a chunk is as many learner iterations as fit in the smaller of
``eval_freq`` and ``checkpoint_freq``); between chunks, in Python: the finished episodes go to
``episodes.csv``, the actor is written as a data-only policy folder and evaluated on the paper
trajectory **in PyBullet** (``evaluations.csv``, the same :func:`evaluate_paper` as the SB3 path),
and checkpoints are written. The run folder is the SB3 path's, with two differences:

* ``best_model/``, ``first_success/``, ``best_success/`` and ``final_model/`` are data-only policy folders
  (``policy.json``, ``actor.safetensors``, ``policy.onnx``): the evaluated model is the shipped format;
* a checkpoint holds ``learner.npz``: every array of the learner's state (networks, optimisers,
  normalisation statistics, the robots' states, the replay buffer, the random key), so ``--resume``
  continues the very computation the run was doing.
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import threading
from pathlib import Path
from typing import Any

import numpy as np

from ...controllers.policy import ActorSpec, Normalization, load_policy, save_policy
from ..checkpoint import write_checkpoint
from ..config import ConfigError, TrainConfig
from ..runlog import (
    EPISODE_FIELDS,
    EVAL_FIELDS,
    REWARD_TERMS,
    _append_rows,
    evaluate_paper,
    success_key,
)
from ..runstate import RunState
from .common import actor_state_dict, layers_from_state_dict
from .ppo import LOG_TERMS
from .settings import build_settings, make_learner

MODEL_DIRS = ("best_model", "first_success", "best_success", "final_model")


def use_compilation_cache() -> None:
    """Keep XLA's compiled programs on disk (``EWIP_JAX_CACHE``, default ``~/.cache/ewip_bullet/jax``;
    ``off`` disables it): a resumed run, a study's next seed and the tests then skip most of the compile."""
    import jax

    where = os.environ.get("EWIP_JAX_CACHE", str(Path.home() / ".cache" / "ewip_bullet" / "jax"))
    if where.lower() in ("off", "0", ""):
        return
    try:
        jax.config.update("jax_compilation_cache_dir", where)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    except (AttributeError, ValueError):  # pragma: no cover - an older jax without the option
        pass


def make_jax_env(cfg: TrainConfig, bank_seed: int = 0):
    """The training env of a config: :class:`~ewip_bullet.envs.jax_env.JaxEWIPEnv` with ``n_envs`` robots."""
    from ...envs import ENV_IDS
    from ...envs.jax_env import JaxEWIPEnv
    from ...trajectory import Trajectory

    kwargs = {**ENV_IDS[cfg.env_id], **cfg.env_kwargs}
    if isinstance(kwargs.get("trajectory"), (list, tuple)):
        kwargs["trajectory"] = Trajectory.from_waypoints(kwargs["trajectory"], name="config")
    try:
        return JaxEWIPEnv(cfg.n_envs, disturbances=cfg.wrappers, bank_seed=bank_seed, **kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{cfg.source}: {cfg.algo}: env: {err}") from None


def learner_for(cfg: TrainConfig, env):
    settings = build_settings(cfg.algo, cfg.hyperparams, cfg.normalize, cfg.noise_type, cfg.noise_std,
                              f"{cfg.source}: {cfg.algo}", ConfigError)
    try:
        return make_learner(cfg.algo, env, settings)
    except ValueError as err:
        raise ConfigError(f"{cfg.source}: {cfg.algo}: {err}") from None


# ------------------------------------------------------------------ the actor as a policy folder

def actor_spec(learner, layers) -> ActorSpec:
    sizes = (int(layers[0]["w"].shape[0]), *(int(l["w"].shape[1]) for l in layers))
    if learner.algo == "ppo":
        return ActorSpec(sizes, learner.s.activation, "clip")
    return ActorSpec(sizes, "relu", "tanh")


def normalization_of(learner, st) -> Normalization | None:
    s = learner.s
    if not s.norm_obs:
        return None
    return Normalization(np.asarray(st.obs_stats.mean, dtype=np.float64), np.asarray(st.obs_stats.var, dtype=np.float64),
                         float(s.clip_obs), float(s.norm_epsilon))


def save_actor(folder: Path, learner, st, meta: dict[str, Any]) -> Path:
    """Write the learner's deterministic actor as a data-only policy folder, replacing ``folder`` whole."""
    layers = learner.actor_layers(st)
    folder = Path(folder)
    tmp, old = folder.with_name(folder.name + ".tmp"), folder.with_name(folder.name + ".old")
    shutil.rmtree(tmp, ignore_errors=True)
    save_policy(tmp, actor_spec(learner, layers), actor_state_dict(layers), normalization_of(learner, st), meta)
    if folder.exists():
        shutil.rmtree(old, ignore_errors=True)
        os.replace(folder, old)
    os.replace(tmp, folder)
    shutil.rmtree(old, ignore_errors=True)
    return folder


def _copy_model(src: Path, dest: Path) -> None:
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(src, tmp)
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(tmp, dest)


# ----------------------------------------------------------------------------- checkpoints

def save_learner_checkpoint(run_dir: Path, st, state: RunState, keep: int = 2) -> Path:
    """``checkpoints/step_<N>/learner.npz`` + ``state.json``, written as the SB3 path's (:func:`write_checkpoint`)."""
    import jax

    def files(folder: Path) -> None:
        leaves = jax.tree.leaves(st)
        with open(folder / "learner.npz", "wb") as f:
            np.savez(f, **{f"leaf_{i:04d}": np.asarray(jax.random.key_data(a) if _is_key(a) else a)
                           for i, a in enumerate(leaves)})
            f.flush()
            os.fsync(f.fileno())

    return write_checkpoint(run_dir, int(st.steps), state, files, keep)


def _is_key(a) -> bool:
    import jax

    return hasattr(a, "dtype") and jax.dtypes.issubdtype(a.dtype, jax.dtypes.prng_key)


def load_learner_checkpoint(path: Path, template):
    """The learner state saved in ``path/learner.npz``, in the structure of ``template`` (a fresh state
    of the same config); a checkpoint of another config is refused."""
    import jax
    import jax.numpy as jnp

    leaves, treedef = jax.tree.flatten(template)
    with np.load(Path(path) / "learner.npz") as data:
        saved = [data[f"leaf_{i:04d}"] for i in range(len(data.files))]
    if len(saved) != len(leaves):
        raise ConfigError(f"{path}: the checkpoint holds {len(saved)} arrays, this config's learner {len(leaves)}: "
                          "it was written by another config")
    out = []
    for i, (a, t) in enumerate(zip(saved, leaves)):
        if _is_key(t):
            out.append(jax.random.wrap_key_data(jnp.asarray(a)))
            continue
        if a.shape != t.shape:
            raise ConfigError(f"{path}: array {i} has shape {a.shape}, this config's learner {t.shape}: "
                              "it was written by another config")
        out.append(jnp.asarray(a, dtype=t.dtype))
    return jax.tree.unflatten(treedef, out)


# ----------------------------------------------------------------------------- init-from

def init_actor_from(learner, st, source: Path, cfg: TrainConfig, control_dt: float | None, trust_pickle: bool = False):
    """Start the actor (and the observation statistics) from a policy folder or a run folder
    (:func:`~ewip_bullet.training.trainer.init_source`'s checks, then normalisation and layer sizes)."""
    import jax.numpy as jnp

    from ..trainer import init_source

    with init_source(source, cfg.env_kwargs, control_dt, trust_pickle) as (source, ctrl):
        meta = ctrl.meta
        if learner.s.norm_obs != (ctrl.normalization is not None):
            raise ConfigError(f"--init-from {source}: the policy was trained "
                              f"{'with' if ctrl.normalization is not None else 'without'} observation normalisation, "
                              f"the config runs {'with' if learner.s.norm_obs else 'without'}")
        import torch

        src = layers_from_state_dict({k: v.detach().numpy() for k, v in ctrl.policy.net.state_dict().items()
                                      if isinstance(v, torch.Tensor)})
        want = learner.actor_layers(st)
        if [tuple(l["w"].shape) for l in src] != [tuple(l["w"].shape) for l in want]:
            raise ConfigError(f"--init-from {source}: actor layers {[l['w'].shape for l in src]} do not match the "
                              f"config's {[tuple(l['w'].shape) for l in want]}")
        layers = [{"w": jnp.asarray(l["w"]), "b": jnp.asarray(l["b"])} for l in src]
        if learner.algo == "sac":  # the mean head; the log-std head keeps its initialisation
            last = st.actor[-1]
            layers[-1] = {"w": last["w"].at[:, :2].set(layers[-1]["w"]), "b": last["b"].at[:2].set(layers[-1]["b"])}
        st = st._replace(actor=layers)
        if hasattr(st, "actor_target") and learner.algo != "sac":
            st = st._replace(actor_target=[{k: jnp.copy(v) for k, v in l.items()} for l in layers])
        if ctrl.normalization is not None:
            n = ctrl.normalization
            st = st._replace(obs_stats=st.obs_stats._replace(mean=jnp.asarray(n.mean, st.obs_stats.mean.dtype),
                                                             var=jnp.asarray(n.var, st.obs_stats.var.dtype),
                                                             count=jnp.asarray(1e6, st.obs_stats.count.dtype)))
        return st, dict(meta)


# ----------------------------------------------------------------------------- the run

def _episode_rows(records: dict[str, Any], base_steps: int, n_envs: int, state: RunState) -> list[dict[str, Any]]:
    """``episodes.csv`` rows of the episodes that ended in a chunk, in step order."""
    done = np.asarray(records["done"]).reshape(-1, n_envs)
    if not done.any():
        return []
    get = {k: np.asarray(records[k]).reshape(done.shape) for k in ("return", "length", "terminated", "rms_x")}
    get["terms"] = np.asarray(records["terms"]).reshape(done.shape + (-1,))
    rows = []
    wall = round(state.wall_s, 2)
    for t, i in zip(*np.nonzero(done)):
        state.episodes += 1
        terms = dict(zip(LOG_TERMS, (float(v) for v in get["terms"][t, i])))
        rows.append({"episode": state.episodes, "timesteps": base_steps + (int(t) + 1) * n_envs, "wall_s": wall,
                     "return": float(get["return"][t, i]), "length": int(get["length"][t, i]),
                     "terminated": int(get["terminated"][t, i]), "tracking_rms_x": float(get["rms_x"][t, i]),
                     **{k: terms.get(k, math.nan) for k in REWARD_TERMS}})
    return rows


def train_fast(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, resume: bool = False,
               max_minutes: float | None = None, verbose: int = 1, init_from: str | Path | None = None,
               trust_pickle: bool = False) -> dict[str, Any]:
    """Train ``cfg`` (``learner: jax``) into the run folder ``out`` (:func:`~ewip_bullet.training.trainer.train`
    holds its lock and removes a new folder that a refusal leaves half-made); returns the run summary.
    ``trust_pickle``: for ``init_from`` an older SB3 run whose statistics are a pickle."""
    import jax

    from ..trainer import (
        _raise_interrupt,
        close_run,
        make_eval_env,
        open_run,
        report,
        write_summary,
    )

    use_compilation_cache()
    env = make_jax_env(cfg)  # everything a config can get wrong fails here, before the run folder exists
    learner = learner_for(cfg, env)
    meta, state, ckpt, done_steps, segment, env_info = open_run(cfg, config_path, seed, out, resume, trust_pickle)
    template = jax.jit(learner.init)(jax.random.key(int(seed)))  # jitted: eager init compiles op by op
    if ckpt is not None:
        st = load_learner_checkpoint(ckpt, template)
    else:
        st = template
        if init_from is not None:
            st, source = init_actor_from(learner, st, Path(init_from), cfg, env_info.get("control_dt"), trust_pickle)
            meta["init_from"] = {"path": str(init_from), "variant": source.get("variant"),
                                 "git_commit": source.get("git_commit")}
            print(f"[train] actor initialised from {init_from}", flush=True)
    del template

    per_iter = learner.steps_per_iteration
    # (capped by the budget: a run shorter than its eval and checkpoint periods stops at its budget)
    chunk = max(1, math.ceil(min(cfg.eval_freq, cfg.checkpoint_freq, cfg.n_timesteps) / per_iter))
    run_chunk = jax.jit(learner.train_iterations, static_argnums=1, donate_argnums=0)
    policy_meta = {"algo": cfg.algo, "learner": "jax", "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
                   "control_dt": env_info.get("control_dt"), "physics_dt": env_info.get("physics_dt", 1e-3),
                   "error_history": env_info.get("error_history", 0), "seed": int(seed)}
    eval_env_fn = lambda: make_eval_env(cfg.env_id, cfg.env_kwargs)  # noqa: E731
    next_eval = (done_steps // cfg.eval_freq + 1) * cfg.eval_freq
    next_ckpt = (done_steps // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq
    status = "finished"
    previous_handler = None
    if threading.current_thread() is threading.main_thread():
        previous_handler = signal.signal(signal.SIGTERM, _raise_interrupt)
    if verbose:
        print(f"[train] jax {cfg.algo}: {cfg.n_envs} robots, {chunk} iterations ({chunk * per_iter} env steps) "
              f"per jitted chunk; compiling", flush=True)
    steps = int(st.steps)
    try:
        while steps < cfg.n_timesteps:
            st, records = run_chunk(st, chunk)
            rows = _episode_rows(records, steps, cfg.n_envs, state)
            steps = int(st.steps)
            _append_rows(out / "episodes.csv", EPISODE_FIELDS, rows)
            stop = False
            if steps >= next_eval:
                next_eval = (steps // cfg.eval_freq + 1) * cfg.eval_freq
                stop = _evaluate(out, learner, st, state, policy_meta, eval_env_fn, cfg, steps, verbose)
            if steps >= next_ckpt:
                next_ckpt = (steps // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq
                save_learner_checkpoint(out, st, state)
            if stop:
                break
            if max_minutes is not None and state.wall_s >= 60.0 * max_minutes:
                print(f"[limit] wall-clock limit {max_minutes:.1f} min reached", flush=True)
                break
        if steps < cfg.n_timesteps:
            status = "stopped"
    except KeyboardInterrupt:
        status = "interrupted"
        print("[train] interrupted: saving a checkpoint", flush=True)
    except Exception as err:  # the record must say so: a study would skip a "finished" run
        status = "failed"
        meta["error"] = f"{type(err).__name__}: {err}"
        raise
    finally:
        if status != "failed":
            save_learner_checkpoint(out, st, state)
            save_actor(out / "final_model", learner, st, {**policy_meta, "steps": steps, "episodes": state.episodes,
                                                            "wall_clock_s": round(state.wall_s, 2)})
        close_run(out, meta, state, steps, status)
        if previous_handler is not None:
            signal.signal(signal.SIGTERM, previous_handler)
    summary = write_summary(out)
    if verbose:
        report(summary, status)
    return summary


def _evaluate(out: Path, learner, st, state: RunState, policy_meta: dict[str, Any], eval_env_fn, cfg: TrainConfig,
              steps: int, verbose: int) -> bool:
    """Evaluate the actor in PyBullet as the shipped policy runs it; keep the best models. True: stop."""
    res_meta = {**policy_meta, "steps": steps, "episodes": state.episodes, "wall_clock_s": round(state.wall_s, 2)}
    candidate = save_actor(out / "eval_model", learner, st, res_meta)
    ctrl = load_policy(candidate)
    env = eval_env_fn()
    try:
        res = evaluate_paper(env, lambda obs: ctrl.policy(obs[None])[0], cfg.eval_episodes)
    finally:
        env.close()
    res = {"timesteps": steps, "episodes": state.episodes, "wall_s": round(state.wall_s, 2), **res}
    _append_rows(out / "evaluations.csv", EVAL_FIELDS, [res])
    if state.best_eval is None or res["return"] > state.best_eval["return"]:
        state.best_eval = res
        _copy_model(candidate, out / "best_model")
    if res["success"]:
        if state.first_success is None:
            state.first_success = res
            _copy_model(candidate, out / "first_success")
        if state.best_success is None or success_key(res) < success_key(state.best_success):
            state.best_success = res
            _copy_model(candidate, out / "best_success")
    if verbose:
        print(f"[eval] steps={res['timesteps']} episodes={res['episodes']} wall={res['wall_s']:.0f}s "
              f"return={res['return']:.2f} len={res['length']} fell={res['fell']} "
              f"final_err={res['final_error_x']:+.3f} rms={res['tracking_rms_x']:.3f} success={res['success']}",
              flush=True)
    if cfg.stop_on_success and res["success"]:
        print("[eval] success: stopping (stop_on_success)", flush=True)
        return True
    return False
