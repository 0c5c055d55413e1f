"""Run one training job: build envs and model from a config, learn with logging,
evaluation and checkpoints, write the run folder's metadata and summary.

Run folder layout::

    run.json              config, git commit, seed, steps, episodes, wall-clock, status
    summary.json / .md    the paper's Table 2 columns (sample time, episodes, mean max reward) and more
    config.yaml           the config as given
    episodes.csv          one row per training episode (return, length, tracking error, reward terms)
    evaluations.csv       one row per evaluation on the paper trajectory
    logs/segment_<k>/     SB3 progress.csv + TensorBoard events (one segment per start/resume)
    checkpoints/          atomic checkpoints (see checkpoint.py), latest.json
    best_model/ first_success/ best_success/ final_model/   model.zip (+ normalization.json) and the actor as a
                          data-only policy (policy.json, actor.safetensors, policy.onnx)
    .lock                 held while a process trains the run (one writer per run folder)

Nothing here unpickles a file unless the caller opts in (``trust_pickle``, ``EWIP_TRUST_PICKLE=1``): only
resuming a Stable-Baselines3 run needs it (its checkpoint's ``model.zip`` holds cloudpickled entries), and
runs written before the normalisation statistics were kept as data.
"""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import functools
import math
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

from ..controllers.policy import PickleRefusedError, pickle_refused, trusted
from ..folder_lock import LOCK_NAME, lock_folder
from ..task import SUCCESS_TOLERANCE
from .checkpoint import latest_checkpoint, load_replay_buffer
from .config import (
    ConfigError,
    TrainConfig,
    algorithm_class,
    build_policy_kwargs,
    load_config,
)
from .normstats import NORMALIZATION_FILE
from .normstats import restore as restore_normalization
from .runlog import truncate_csv
from .runstate import RunState, write_json_atomic

#: Episodes averaged for the "mean max reward" column (MATLAB RL Toolbox's default
#: ScoreAveragingWindowLength, which the paper's Simulink training most likely used).
SCORE_WINDOW = 5


def make_env(env_id: str, env_kwargs: dict[str, Any] | None = None, wrappers: list[dict[str, Any]] | None = None):
    """Create one env with the config's disturbance wrappers (module-level, so SubprocVecEnv
    workers can pickle it)."""
    import ewip_bullet  # noqa: F401  (registers EWIP-v0 / EWIP-EH-v0)

    from ..envs.wrappers import apply_wrappers

    kwargs = dict(env_kwargs or {})
    if isinstance(kwargs.get("trajectory"), (list, tuple)):
        # A YAML config gives a training reference as waypoints [[t, x, z], ...].
        from ..trajectory import Trajectory

        kwargs["trajectory"] = Trajectory.from_waypoints(kwargs["trajectory"], name="config")
    return apply_wrappers(gym.make(env_id, **kwargs), wrappers)


def make_train_vec_env(cfg: TrainConfig, seed: int):
    """The training envs as an SB3 ``VecEnv``: ``n_envs`` PyBullet envs (in-process or in
    subprocesses), or one batched analytic env of ``n_envs`` robots (``backend: analytic``)."""
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if cfg.backend == "analytic":
        from ..envs import ENV_IDS
        from ..envs.vector import EWIPVectorEnv
        from .vec_env import SB3VecEnv

        if cfg.env_id not in ENV_IDS:
            raise ConfigError(f"backend: analytic runs the E-WIP envs {sorted(ENV_IDS)}, not {cfg.env_id!r}")
        kwargs = {**ENV_IDS[cfg.env_id], **cfg.env_kwargs}
        if isinstance(kwargs.get("trajectory"), (list, tuple)):
            from ..trajectory import Trajectory

            kwargs["trajectory"] = Trajectory.from_waypoints(kwargs["trajectory"], name="config")
        venv = SB3VecEnv(EWIPVectorEnv(cfg.n_envs, autoreset_mode="same_step", disturbances=cfg.wrappers, **kwargs))
        venv.seed(seed)
        return VecMonitor(venv)
    vec_cls = SubprocVecEnv if (cfg.n_envs > 1 and cfg.vec_env == "subproc") else DummyVecEnv
    return make_vec_env(functools.partial(make_env, cfg.env_id), n_envs=cfg.n_envs, seed=seed,
                        env_kwargs={"env_kwargs": cfg.env_kwargs, "wrappers": cfg.wrappers}, vec_env_cls=vec_cls)


def make_eval_env(env_id: str, env_kwargs: dict[str, Any] | None = None):
    """The evaluation env: the paper trajectory from rest, no disturbance wrappers
    (:class:`~ewip_bullet.training.callbacks.PaperEval` adds start noise for its later episodes)."""
    kwargs = dict(env_kwargs or {})
    if env_id.startswith("EWIP"):
        from ..trajectory import PAPER_TRAJECTORY

        kwargs["trajectory"] = PAPER_TRAJECTORY
        kwargs["reset_noise_scale"] = 0.0
    return make_env(env_id, kwargs)


def _live_actor_linears(model) -> list:
    """The live ``nn.Linear`` layers of an SB3 model's deterministic actor (the layout of
    :func:`~ewip_bullet.training.export.sb3_actor`); DDPG's target actor too."""
    from torch import nn

    policy = model.policy
    if hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        groups = [list(policy.actor.mu), list(policy.actor_target.mu)]
    else:
        groups = [list(policy.mlp_extractor.policy_net) + [policy.action_net]]
    return [[m for m in g if isinstance(m, nn.Linear)] for g in groups]


#: Env options that change what an observation means: a source policy must have the config's.
_OBSERVATION_OPTIONS = ("relative_observation", "reference_preview", "integral_error")


@contextlib.contextmanager
def init_source(source: str | Path, env_kwargs: dict[str, Any] | None, control_dt: float | None,
                trust_pickle: bool = False):
    """``--init-from``'s source as a loaded controller (either learner): a data-only policy folder, or a run
    folder (its best_success, else final_model, else best_model, exported first: the project's own run).
    Checks what must match whatever the learner: the control period and the observation options."""
    import tempfile

    from ..controllers.policy import load_policy
    from .export import export_policy

    source = Path(source)
    with tempfile.TemporaryDirectory(prefix="ewip_init_") as tmp:
        if (source / "run.json").exists():
            choice = next((w for w in ("best_success", "final_model", "best_model") if (source / w).exists()), None)
            if choice is None:
                raise ConfigError(f"--init-from {source}: the run has no best_success, final_model or best_model")
            try:
                source = export_policy(source, Path(tmp) / "policy", which=choice, trust_pickle=trust_pickle)
            except (OSError, ValueError) as err:  # a pickle not opted into, a changed file: named
                raise ConfigError(f"--init-from {source}: {err}") from None
        try:
            ctrl = load_policy(source)
        except (OSError, ValueError) as err:
            raise ConfigError(f"--init-from {source}: {err}") from None
        meta = ctrl.meta
        if control_dt is not None and abs(float(meta["control_dt"]) - float(control_dt)) > 1e-12:
            raise ConfigError(f"--init-from {source}: the policy acts every {meta['control_dt']} s, the config "
                              f"every {control_dt} s")
        mine, theirs = dict(env_kwargs or {}), dict(meta.get("env_kwargs") or {})
        for key in _OBSERVATION_OPTIONS:
            if mine.get(key) != theirs.get(key):
                raise ConfigError(f"--init-from {source}: env option {key} is {theirs.get(key)!r} there, "
                                  f"{mine.get(key)!r} in the config: the observations would mean different things")
        yield source, ctrl


def init_from_policy(model, venv, source: str | Path, env_kwargs: dict[str, Any] | None = None,
                     control_dt: float | None = None, trust_pickle: bool = False) -> dict[str, Any]:
    """Start ``model`` from a trained actor (:func:`init_source`): the actor's weights are copied (the
    critic starts fresh) and, with ``VecNormalize``, its observation statistics. Returns the source's
    metadata. The architectures must match."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    from .export import sb3_actor

    with init_source(source, env_kwargs, control_dt, trust_pickle) as (source, ctrl):
        normalizes = isinstance(venv, VecNormalize) and venv.norm_obs
        if normalizes != (ctrl.normalization is not None):
            raise ConfigError(f"--init-from {source}: the policy was trained "
                              f"{'with' if ctrl.normalization is not None else 'without'} observation normalisation, "
                              f"the config runs {'with' if normalizes else 'without'}")
        want, _ = sb3_actor(model)
        got = ctrl.policy.net
        src_spec = tuple(m.out_features for m in got if isinstance(m, torch.nn.Linear))
        if tuple(want.layers[1:]) != src_spec or want.layers[0] != got[0].in_features:
            raise ConfigError(f"--init-from {source}: actor layers {[got[0].in_features, *src_spec]} do not match "
                              f"the config's {list(want.layers)}")
        src_linears = [m for m in got if isinstance(m, torch.nn.Linear)]
        with torch.no_grad():
            for group in _live_actor_linears(model):
                for dst, src in zip(group, src_linears):
                    dst.weight.copy_(src.weight)
                    dst.bias.copy_(src.bias)
        norm = ctrl.normalization
        if isinstance(venv, VecNormalize) and venv.norm_obs and norm is not None:
            venv.obs_rms.mean = np.array(norm.mean, dtype=np.float64)
            venv.obs_rms.var = np.array(norm.var, dtype=np.float64)
            venv.obs_rms.count = 1e6  # the source's statistics, not washed out by the first batches
        return dict(ctrl.meta)


def git_commit(where: str | Path = ".") -> str:
    """HEAD of the git checkout holding ``where`` (the config file; ``+dirty`` when tracked files
    changed), or ``"unknown"`` outside one."""
    folder = Path(where).resolve()
    folder = folder if folder.is_dir() else folder.parent
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=folder, capture_output=True, text=True,
                             check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=folder,
                               capture_output=True, text=True).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def code_commit(config_path: str | Path) -> str:
    """The commit of the code that trains: the checkout holding this package (an editable install or a
    worktree), else the one holding the config. A study's run folders may live outside any checkout."""
    here = git_commit(Path(__file__).resolve().parent)
    return here if here != "unknown" else git_commit(config_path)


def _raise_interrupt(signum, frame):  # pragma: no cover - exercised by `kill`
    raise KeyboardInterrupt


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _action_noise(cfg: TrainConfig, n_actions: int):
    from stable_baselines3.common.noise import (
        NormalActionNoise,
        OrnsteinUhlenbeckActionNoise,
    )

    if cfg.noise_type is None or cfg.noise_std == 0:
        return None
    mean, sigma = np.zeros(n_actions), cfg.noise_std * np.ones(n_actions)
    if cfg.noise_type == "normal":
        return NormalActionNoise(mean, sigma)
    return OrnsteinUhlenbeckActionNoise(mean, sigma)


def _env_info(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """Control period and error-history length of the env a config trains on."""
    env = make_env(env_id, env_kwargs)
    try:
        u = env.unwrapped
        info = {"observation_dim": int(np.prod(env.observation_space.shape)),
                "action_dim": int(np.prod(env.action_space.shape))}
        for k in ("control_dt", "error_history", "physics_dt"):
            if hasattr(u, k):
                info[k] = float(getattr(u, k)) if k != "error_history" else int(getattr(u, k))
        if "control_dt" not in info and "control_dt" in env_kwargs:
            info["control_dt"] = float(env_kwargs["control_dt"])
        return info
    finally:
        env.close()


def mean_max_reward(returns: list[float], window: int = SCORE_WINDOW) -> float:
    """The highest mean return over ``window`` consecutive episodes (nan with no episodes)."""
    r = np.asarray([x for x in returns if math.isfinite(x)], dtype=float)
    if len(r) == 0:
        return math.nan
    w = min(window, len(r))
    c = np.convolve(r, np.ones(w) / w, mode="valid")
    return float(c.max())


def _read_csv(path: Path) -> list[dict[str, str]]:
    if not path.exists():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_summary(run_dir: Path) -> dict[str, Any]:
    """Summarise a run folder (Table 2 columns + timing + evaluation results)."""
    run_dir = Path(run_dir)
    meta = _load_json(run_dir / "run.json")
    eps = _read_csv(run_dir / "episodes.csv")
    evals = _read_csv(run_dir / "evaluations.csv")
    returns = [float(r["return"]) for r in eps]
    first = next((e for e in evals if int(e["success"])), None)
    successes = [e for e in evals if int(e["success"])]
    best_success = (min(successes, key=lambda e: (abs(float(e["final_error_x"])) >= 0.5 * SUCCESS_TOLERANCE, float(e["tracking_rms_x"])))
                    if successes else None)
    best_eval = max(evals, key=lambda e: float(e["return"])) if evals else None
    summary = {
        "variant": meta.get("variant"), "algo": meta.get("algo"), "config": meta.get("config_path"),
        "seed": meta.get("seed"),
        "sample_time_s": meta.get("env", {}).get("control_dt"),
        # A run killed without a chance to write run.json (kill -9) is summarised from its logs.
        "episodes": max(int(meta.get("episodes") or 0), len(eps)),
        "mean_max_reward": mean_max_reward(returns),
        "mean_max_reward_window": SCORE_WINDOW,
        "env_steps": max([int(meta.get("num_timesteps") or 0)] + [int(r["timesteps"]) for r in eps[-1:] + evals[-1:]]),
        "wall_clock_min": round(max([float(meta.get("wall_s") or 0.0)]
                                    + [float(r["wall_s"]) for r in eps[-1:] + evals[-1:]]) / 60, 2),
        "best_eval_return": float(best_eval["return"]) if best_eval else None,
        "first_success": None if first is None else {
            "env_steps": int(first["timesteps"]), "episodes": int(first["episodes"]),
            "wall_clock_min": round(float(first["wall_s"]) / 60, 2),
            "tracking_rms_x": float(first["tracking_rms_x"]), "final_error_x": float(first["final_error_x"])},
        "best_success": None if best_success is None else {
            "env_steps": int(best_success["timesteps"]), "tracking_rms_x": float(best_success["tracking_rms_x"]),
            "final_error_x": float(best_success["final_error_x"])},
        "status": meta.get("status"),
    }
    write_json_atomic(run_dir / "summary.json", summary)
    fs = summary["first_success"]
    lines = [
        f"# {summary['variant']} (seed {summary['seed']})", "",
        "| Sample time [s] | Episodes | Mean max reward | Env steps | Wall-clock [min] | First success (steps / episodes / min) |",
        "|---|---|---|---|---|---|",
        f"| {summary['sample_time_s']} | {summary['episodes']} | {summary['mean_max_reward']:.2f} | "
        f"{summary['env_steps']} | {summary['wall_clock_min']} | "
        + (f"{fs['env_steps']} / {fs['episodes']} / {fs['wall_clock_min']}" if fs else "none") + " |", "",
        f"Mean max reward: the best mean return over {SCORE_WINDOW} consecutive training episodes.",
    ]
    (run_dir / "summary.md").write_text("\n".join(lines) + "\n")
    return summary


def _load_json(path: Path) -> dict[str, Any]:
    import json

    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        return {}


#: What other tools put in a run folder before its run starts: a study's or a tune trial's log and lock.
_BEFORE_THE_RUN = ("study.log", "tune.log", ".tune.lock", LOCK_NAME)


def check_run_folder(out: Path, config_path: str | Path) -> None:
    """``--out`` must be a new or empty folder, a run folder (``run.json``), or one holding only what a study
    or a tune puts there before its run starts (the config trained among it): never a folder of other files."""
    if not out.exists():
        return
    if not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a run folder")
    if (out / "run.json").exists():
        return
    own = set(_BEFORE_THE_RUN)
    if Path(config_path).resolve().parent == out.resolve():
        own.add(Path(config_path).name)
    others = sorted(p.name for p in out.iterdir() if p.name not in own)
    if others:
        raise ConfigError(f"--out {out} is not a run folder (no run.json) and holds other files "
                          f"({', '.join(others[:5])}{', ...' if len(others) > 5 else ''}); give a new or empty folder")


def open_run(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, resume: bool,
             trust_pickle: bool = False):
    """Start or resume the run folder ``out`` (either learner): find the checkpoint to resume, trim the
    logs written after it, write ``run.json`` (status ``running``) and ``config.yaml``. Returns
    ``(meta, state, ckpt, done_steps, segment, env_info)``. A resume must give the run's config and seed,
    and a Stable-Baselines3 checkpoint (a pickle) is resumed only when trusted; all checked before anything
    in the folder changes."""
    if not resume and (out / "run.json").exists():
        raise FileExistsError(f"{out} already holds a run; use --resume to continue it or choose another --out")
    if resume and (out / "run.json").exists():
        recorded = _load_json(out / "run.json")
        before = recorded.get("config")
        if before is not None and before != cfg.to_dict():
            raise ConfigError(f"--resume {out}: the run was trained from another config than {config_path} "
                              f"(compare {out / 'config.yaml'}); resume it with that one or choose another --out")
        if recorded.get("seed") is not None and int(recorded["seed"]) != int(seed):
            raise ConfigError(f"--resume {out}: the run was trained with --seed {recorded['seed']}, not {seed}; "
                              f"resume it with --seed {recorded['seed']} or choose another --out")
    try:  # the env's own checks of env_kwargs, before the run folder exists
        env_info = _env_info(cfg.env_id, cfg.env_kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{config_path}: {cfg.algo}: env_kwargs: {err}") from None
    ckpt = latest_checkpoint(out) if resume else None
    if ckpt is not None and (ckpt / "model.zip").exists() and not trusted(trust_pickle):
        raise pickle_refused(ckpt / "model.zip", " to resume a Stable-Baselines3 run (its optimiser and counters)")
    out.mkdir(parents=True, exist_ok=True)
    meta = _load_json(out / "run.json") if ckpt is not None else {}
    if ckpt is not None:
        st = _load_json(ckpt / "state.json")
        state = RunState.from_dict(st)
        done_steps = int(st["num_timesteps"])
        # Drop log rows written after the checkpoint: that work is redone.
        truncate_csv(out / "episodes.csv", lambda r: int(r["episode"]) <= state.episodes)
        truncate_csv(out / "evaluations.csv", lambda r: int(r["timesteps"]) <= done_steps)
        segment = len(meta.get("segments", [])) + 1
        print(f"[resume] from {ckpt.name}: {done_steps} steps, {state.episodes} episodes, "
              f"{state.wall_s / 60:.1f} min", flush=True)
    else:
        if resume:
            print(f"[resume] no checkpoint in {out}: starting a new run", flush=True)
            for name in ("episodes.csv", "evaluations.csv"):
                (out / name).unlink(missing_ok=True)
        state, done_steps, segment = RunState(), 0, 1
        meta = {}

    variant = Path(config_path).stem
    meta.update({
        "variant": meta.get("variant", variant), "algo": cfg.algo, "learner": cfg.learner,
        "config_path": str(config_path), "config": cfg.to_dict(), "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
        "env": env_info, "seed": int(seed), "n_envs": cfg.n_envs, "n_timesteps": cfg.n_timesteps,
        "git_commit": meta.get("git_commit", code_commit(config_path)), "python": sys.version.split()[0],
        "started": meta.get("started", _now()), "status": "running",
    })
    meta.setdefault("segments", []).append({"started": _now(), "from_steps": done_steps,
                                            "git_commit": code_commit(config_path)})
    meta.update({"num_timesteps": done_steps, "episodes": state.episodes, "wall_s": state.wall_s})
    write_json_atomic(out / "run.json", meta)
    (out / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict(), sort_keys=False))
    return meta, state, ckpt, done_steps, segment, env_info


def close_run(out: Path, meta: dict[str, Any], state: RunState, num_timesteps: int, status: str) -> None:
    """Write the run's final ``run.json`` (either learner)."""
    meta.update({"num_timesteps": int(num_timesteps), "episodes": state.episodes, "wall_s": state.wall_s,
                 "ended": _now(), "status": status, "first_success": state.first_success,
                 "best_eval": state.best_eval, "best_success": state.best_success})
    meta["segments"][-1].update({"ended": _now(), "to_steps": int(num_timesteps)})
    write_json_atomic(out / "run.json", meta)


def report(summary: dict[str, Any], status: str) -> None:
    print(f"[train] {status}: {summary['env_steps']} steps, {summary['episodes']} episodes, "
          f"{summary['wall_clock_min']} min; mean max reward {summary['mean_max_reward']:.2f}; "
          f"first success: {summary['first_success']}", flush=True)


def train(config_path: str | Path, seed: int, out: str | Path, n_envs: int | None = None,
          total_timesteps: int | None = None, resume: bool = False, progress_bar: bool | None = None,
          max_minutes: float | None = None, verbose: int = 1,
          stop_on_success: bool | None = None, init_from: str | Path | None = None,
          trust_pickle: bool = False) -> dict[str, Any]:
    """Train one variant; returns the run summary. See the module docstring for the outputs.

    A config with ``learner: jax`` trains with the jitted learner (:mod:`ewip_bullet.training.fast`)
    into the same run folder layout. One process at a time trains a run folder (its ``.lock``);
    ``trust_pickle`` allows resuming a Stable-Baselines3 checkpoint and reading an older run's pickles."""
    cfg = load_config(config_path)
    if n_envs is not None:
        cfg.n_envs = int(n_envs)
    if total_timesteps is not None:
        cfg.n_timesteps = int(total_timesteps)
    if stop_on_success is not None:
        cfg.stop_on_success = bool(stop_on_success)
    out = Path(out)
    check_run_folder(out, config_path)
    fresh = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(out, f"ewip train {out}")
    try:
        if cfg.learner == "jax":
            from .fast.trainer import train_fast

            return train_fast(cfg, config_path, seed, out, resume=resume, max_minutes=max_minutes, verbose=verbose,
                              init_from=init_from, trust_pickle=trust_pickle)
        return _train_sb3(cfg, config_path, seed, out, resume, progress_bar, max_minutes, verbose, init_from,
                          trust_pickle)
    except (ConfigError, PickleRefusedError):
        if fresh:  # no half-made run folder: a corrected rerun must not need --resume
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        lock.release()
        if fresh and out.is_dir() and [p.name for p in out.iterdir()] == [LOCK_NAME]:
            shutil.rmtree(out, ignore_errors=True)


def _train_sb3(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, resume: bool,
               progress_bar: bool | None, max_minutes: float | None, verbose: int, init_from: str | Path | None,
               trust_pickle: bool) -> dict[str, Any]:
    """:func:`train` with Stable-Baselines3."""
    import torch
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    from .callbacks import Checkpointer, EpisodeLogger, PaperEval, WallClockLimit

    if cfg.warm_start is not None and init_from is not None:
        raise ConfigError(f"{config_path}: warm_start and --init-from both set the starting policy; use one")
    meta, state, ckpt, done_steps, segment, env_info = open_run(cfg, config_path, seed, out, resume, trust_pickle)
    torch.set_num_threads(cfg.torch_threads)

    # Seeds: env k of segment s gets seed + k + 1000 s, so a resumed run does not replay
    # the first segment's episodes; the model (torch, numpy, action noise) gets ``seed``.
    env_seed = int(seed) + 1000 * (segment - 1)
    set_random_seed(env_seed)
    venv = make_train_vec_env(cfg, env_seed)
    if cfg.normalize is not None:
        resumed = ckpt is not None and any((ckpt / f).exists() for f in (NORMALIZATION_FILE, "vecnormalize.pkl"))
        if resumed:
            if (ckpt / NORMALIZATION_FILE).exists():
                venv = restore_normalization(venv, ckpt / NORMALIZATION_FILE)
            else:  # an older checkpoint's pickle: trusted, as its model.zip had to be (open_run)
                venv = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), venv)
            # A warm start's frozen statistics stay frozen (warm_start.freeze_normalization).
            venv.training = not (cfg.warm_start is not None and cfg.warm_start.freeze_normalization)
        else:
            venv = VecNormalize(venv, gamma=cfg.hyperparams.get("gamma", 0.99), **cfg.normalize)

    # What the data-only actor of each saved model records (as the jitted learner's).
    policy_meta = {"algo": cfg.algo, "learner": "sb3", "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
                   "control_dt": env_info.get("control_dt"), "physics_dt": env_info.get("physics_dt", 1e-3),
                   "error_history": env_info.get("error_history", 0), "seed": int(seed)}
    algo_cls = algorithm_class(cfg.algo)
    if ckpt is not None:
        model = algo_cls.load(ckpt / "model.zip", env=venv, device="cpu", print_system_info=False)
        if cfg.algo == "ddpg" and (ckpt / "replay_buffer.npz").exists():
            load_replay_buffer(model.replay_buffer, ckpt / "replay_buffer.npz")
        model.action_noise = _action_noise(cfg, venv.action_space.shape[0])
        model._last_obs = None  # saved in the zip; the fresh envs must be reset instead
    else:
        hp = dict(cfg.hyperparams)
        if "policy_kwargs" in hp:
            hp["policy_kwargs"] = build_policy_kwargs(hp["policy_kwargs"])
        extra = {"action_noise": _action_noise(cfg, venv.action_space.shape[0])} if cfg.algo == "ddpg" else {}
        try:
            model = algo_cls(cfg.policy, venv, seed=int(seed), device="cpu", verbose=0, **extra, **hp)
        except (TypeError, ValueError, AssertionError) as err:  # SB3's own checks of the settings
            raise ConfigError(f"{config_path}: {cfg.algo}: Stable-Baselines3 refused the settings: {err}") from None
        if init_from is not None:
            source = init_from_policy(model, venv, init_from, cfg.env_kwargs, env_info.get("control_dt"), trust_pickle)
            meta["init_from"] = {"path": str(init_from), "variant": source.get("variant"),
                                 "git_commit": source.get("git_commit")}
            print(f"[train] actor initialised from {init_from}", flush=True)
        if cfg.warm_start is not None:
            from .checkpoint import save_model_dir
            from .warm_start import warm_start_ppo

            # Behaviour cloning + DAgger of the scripted expert (in the training env, its wrappers too); the
            # time counts in the run's wall-clock. The warm-started model is kept in warm_start/.
            meta["warm_start"] = warm_start_ppo(
                model, venv, cfg.warm_start, functools.partial(make_env, cfg.env_id, cfg.env_kwargs, cfg.wrappers),
                int(seed), out=out, gamma=float(cfg.hyperparams.get("gamma", 0.99)), verbose=verbose)
            save_model_dir(model, out / "warm_start", {**policy_meta, "model": "warm_start", "steps": 0})
            write_json_atomic(out / "run.json", meta)
    model.set_logger(configure(str(out / "logs" / f"segment_{segment}"), ["csv", "tensorboard"]))

    episode_logger = EpisodeLogger(out / "episodes.csv", state)
    evaluator = PaperEval(functools.partial(make_eval_env, cfg.env_id, cfg.env_kwargs), out, state,
                          cfg.eval_freq, episode_logger, stop_on_success=cfg.stop_on_success,
                          eval_episodes=cfg.eval_episodes, verbose=verbose, policy_meta=policy_meta)
    checkpointer = Checkpointer(out, state, cfg.checkpoint_freq, episode_logger)
    callbacks = [episode_logger, evaluator, checkpointer]
    if max_minutes is not None:
        callbacks.append(WallClockLimit(state, max_minutes))
    if progress_bar is None:
        progress_bar = sys.stderr.isatty()

    remaining = cfg.n_timesteps - done_steps
    status = "finished"
    # SIGTERM (plain `kill`) ends the run like Ctrl-C: a last checkpoint and the metadata.
    previous_handler = None
    if threading.current_thread() is threading.main_thread():
        previous_handler = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        if remaining > 0:
            model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=ckpt is None,
                        progress_bar=progress_bar, log_interval=1 if cfg.algo == "ppo" else 10)
        if model.num_timesteps < cfg.n_timesteps:
            status = "stopped"   # stop_on_success or the wall-clock limit
    except KeyboardInterrupt:
        status = "interrupted"
        print("[train] interrupted: saving a checkpoint", flush=True)
    except Exception as err:  # the record must not say finished: a study would skip the run as done
        status = "failed"
        meta["error"] = f"{type(err).__name__}: {err}"
        raise
    finally:
        episode_logger.flush()
        if getattr(checkpointer, "model", None) is not None:  # learn() ran (a resume at the end does not)
            checkpointer.save()
        from .checkpoint import save_model_dir

        save_model_dir(model, out / "final_model", {**policy_meta, "model": "final_model",
                                                    "steps": model.num_timesteps, "episodes": state.episodes})
        close_run(out, meta, state, model.num_timesteps, status)
        venv.close()
        if previous_handler is not None:
            signal.signal(signal.SIGTERM, previous_handler)
    summary = write_summary(out)
    if verbose:
        report(summary, status)
    return summary
