"""The Stable-Baselines3 learner (``learner: sb3``, the default): its training envs, its model (new, resumed
or started from ``--init-from``), and :class:`SB3Learner`, which the run harness (:mod:`.harness`) drives.

A Stable-Baselines3 run folder's models are ``model.zip`` (+ ``normalization.json``) beside the data-only
actor; its checkpoints hold ``model.zip`` and, off-policy, ``replay_buffer.npz`` (:mod:`.checkpoint`).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

from ..controllers.policy import PolicyController, SB3Policy, policy_controller, save_policy
from ..envs import ENV_IDS
from ..envs.vector import EWIPVectorEnv
from .callbacks import EpisodeLogger, RunCallback
from .checkpoint import load_replay_buffer, replace_folder, save_replay_buffer, write_checkpoint
from .config import ConfigError, TrainConfig, algorithm_class, build_policy_kwargs
from .env_factory import make_env, with_trajectory
from .export import sb3_actor
from .harness import Run, RunOptions, normalization_mismatch
from .normstats import NORMALIZATION_FILE, observation_normalization, save_statistics
from .normstats import restore as restore_normalization
from .runstate import RunState, write_json_atomic
from .vec_env import SB3VecEnv
from .warm_start import warm_start_ppo


def make_train_vec_env(cfg: TrainConfig, seed: int):
    """The training envs as an SB3 ``VecEnv``: ``n_envs`` PyBullet envs (in-process or in
    subprocesses), or one batched analytic env of ``n_envs`` robots (``backend: analytic``)."""
    if cfg.backend == "analytic":
        if cfg.env_id not in ENV_IDS:
            raise ConfigError(f"backend: analytic runs the E-WIP envs {sorted(ENV_IDS)}, not {cfg.env_id!r}")
        kwargs = with_trajectory({**ENV_IDS[cfg.env_id], **cfg.env_kwargs})
        venv = SB3VecEnv(EWIPVectorEnv(cfg.n_envs, autoreset_mode="same_step", disturbances=cfg.wrappers, **kwargs))
        venv.seed(seed)
        return VecMonitor(venv)
    vec_cls = SubprocVecEnv if (cfg.n_envs > 1 and cfg.vec_env == "subproc") else DummyVecEnv
    return make_vec_env(functools.partial(make_env, cfg.env_id), n_envs=cfg.n_envs, seed=seed,
                        env_kwargs={"env_kwargs": cfg.env_kwargs, "wrappers": cfg.wrappers}, vec_env_cls=vec_cls)


def action_noise(cfg: TrainConfig, n_actions: int):
    """The config's exploration noise for an off-policy model (None without one)."""
    if cfg.noise_type is None or cfg.noise_std == 0:
        return None
    mean, sigma = np.zeros(n_actions), cfg.noise_std * np.ones(n_actions)
    if cfg.noise_type == "normal":
        return NormalActionNoise(mean, sigma)
    return OrnsteinUhlenbeckActionNoise(mean, sigma)


def _normalized(venv, cfg: TrainConfig, ckpt: Path | None):
    """``venv`` under the config's ``VecNormalize``, with a resumed checkpoint's statistics."""
    if cfg.normalize is None:
        return venv
    if ckpt is None or not any((ckpt / f).exists() for f in (NORMALIZATION_FILE, "vecnormalize.pkl")):
        return VecNormalize(venv, gamma=cfg.hyperparams.get("gamma", 0.99), **cfg.normalize)
    if (ckpt / NORMALIZATION_FILE).exists():
        venv = restore_normalization(venv, ckpt / NORMALIZATION_FILE)
    else:  # an older checkpoint's pickle: trusted, as its model.zip had to be (open_run)
        venv = VecNormalize.load(str(ckpt / "vecnormalize.pkl"), venv)
    # A warm start's frozen statistics stay frozen (warm_start.freeze_normalization).
    venv.training = not (cfg.warm_start is not None and cfg.warm_start.freeze_normalization)
    return venv


def _model(cfg: TrainConfig, config_path: str | Path, seed: int, venv, ckpt: Path | None):
    """The SB3 model: resumed from ``ckpt`` (its replay buffer too), or new from the config's settings."""
    algo_cls = algorithm_class(cfg.algo)
    if ckpt is not None:
        model = algo_cls.load(ckpt / "model.zip", env=venv, device="cpu", print_system_info=False)
        if cfg.algo != "ppo" and (ckpt / "replay_buffer.npz").exists():
            load_replay_buffer(model.replay_buffer, ckpt / "replay_buffer.npz")
        if cfg.algo in ("ddpg", "td3"):
            model.action_noise = action_noise(cfg, venv.action_space.shape[0])
        model._last_obs = None  # saved in the zip; the fresh envs must be reset instead
        return model
    hp = dict(cfg.hyperparams)
    if "policy_kwargs" in hp:
        hp["policy_kwargs"] = build_policy_kwargs(hp["policy_kwargs"])
    extra = {"action_noise": action_noise(cfg, venv.action_space.shape[0])} if cfg.algo in ("ddpg", "td3") else {}
    try:
        return algo_cls(cfg.policy, venv, seed=int(seed), device="cpu", verbose=0, **extra, **hp)
    except (TypeError, ValueError, AssertionError) as err:  # SB3's own checks of the settings
        raise ConfigError(f"{config_path}: {cfg.algo}: Stable-Baselines3 refused the settings: {err}") from None


def _write_model_files(model, folder: Path) -> None:
    model.save(folder / "model.zip")
    env = model.get_env()
    if isinstance(env, VecNormalize):
        save_statistics(env, folder / NORMALIZATION_FILE)


def save_model_dir(model, folder: Path, policy_meta: dict[str, Any] | None = None) -> None:
    """Save ``model.zip`` (+ ``normalization.json``) into ``folder``, replacing it whole; with ``policy_meta``
    (algorithm, env id and kwargs, control period, …) also its deterministic actor as a data-only policy
    (``policy.json``, ``actor.safetensors``, ``policy.onnx``), which export, ``--init-from`` and the
    evaluations read without unpickling anything."""
    def files(tmp: Path) -> None:
        _write_model_files(model, tmp)
        if policy_meta is not None:
            spec, state_dict = sb3_actor(model)
            save_policy(tmp, spec, state_dict, observation_normalization(model.get_env()), policy_meta)

    replace_folder(folder, files)


def save_sb3_checkpoint(model, run_dir: Path, state: RunState, keep: int = 2) -> Path:
    """Write a complete SB3 checkpoint atomically (:func:`~.checkpoint.write_checkpoint`): ``model.zip``,
    the normalisation statistics and, off-policy, the replay buffer; returns its folder."""
    def files(folder: Path) -> None:
        _write_model_files(model, folder)
        if getattr(model, "replay_buffer", None) is not None:
            save_replay_buffer(model.replay_buffer, folder / "replay_buffer.npz")

    return write_checkpoint(run_dir, model.num_timesteps, state, files, keep)


def _live_actor_linears(model) -> list:
    """The live ``nn.Linear`` layers of an SB3 model's deterministic actor (the layout of
    :func:`~ewip_bullet.training.export.sb3_actor`); DDPG's and TD3's target actor too."""
    policy = model.policy
    if hasattr(policy, "actor") and hasattr(policy.actor, "latent_pi"):   # SAC: no target actor
        groups = [list(policy.actor.latent_pi) + [policy.actor.mu]]
    elif hasattr(policy, "actor") and hasattr(policy.actor, "mu"):
        groups = [list(policy.actor.mu), list(policy.actor_target.mu)]
    else:
        groups = [list(policy.mlp_extractor.policy_net) + [policy.action_net]]
    return [[m for m in g if isinstance(m, torch.nn.Linear)] for g in groups]


class SB3Learner:
    """A Stable-Baselines3 model and its training envs, as the harness drives them (:class:`~.harness.Learner`)."""

    #: The model outlives a step that raised: the final model and checkpoint keep its last state.
    saves_after_failure = True

    def __init__(self, model, venv, run: Run) -> None:
        self.model, self.venv, self.out, self.state = model, venv, run.out, run.state
        self.resumed = run.ckpt is not None
        self.options = run.options
        self.episodes = EpisodeLogger(run.out / "episodes.csv", run.state, run.task)
        self._learned = False

    @property
    def steps(self) -> int:
        return int(self.model.num_timesteps)

    def learn(self, run: Run) -> None:
        remaining = run.cfg.n_timesteps - run.done_steps
        if remaining <= 0:
            return
        progress_bar = sys.stderr.isatty() if self.options.progress_bar is None else self.options.progress_bar
        self._learned = True
        self.model.learn(total_timesteps=remaining, callback=[self.episodes, RunCallback(run)],
                         reset_num_timesteps=not self.resumed, progress_bar=progress_bar,
                         log_interval=1 if run.cfg.algo == "ppo" else 10)

    def controller(self, meta: dict[str, Any]):
        """The live model behind the shipped policy's controller (:func:`policy_controller`: the robot's): the
        observation it builds, the training envs' normalisation statistics as they stand, ``model.predict``."""
        norm = observation_normalization(self.venv)
        return policy_controller(SB3Policy(self.model, norm), meta, normalization=norm)

    def save_model(self, folder: Path, meta: dict[str, Any]) -> None:
        save_model_dir(self.model, folder, meta)

    def save_checkpoint(self) -> None:
        if self._learned:  # a resume of a finished run learns nothing: its last checkpoint stands
            self.episodes.flush()
            save_sb3_checkpoint(self.model, self.out, self.state)

    def start_from(self, ctrl: PolicyController, source: Path) -> None:
        """Copy the actor's weights (the critic starts fresh) and, with ``VecNormalize``, its observation
        statistics. The architectures must match."""
        venv = self.model.get_env()
        normalizes = isinstance(venv, VecNormalize) and venv.norm_obs
        if normalizes != (ctrl.normalization is not None):
            raise normalization_mismatch(source, ctrl.normalization is not None, normalizes)
        want, _ = sb3_actor(self.model)
        got = ctrl.policy.net
        src_linears = [m for m in got if isinstance(m, torch.nn.Linear)]
        src_spec = tuple(m.out_features for m in src_linears)
        if tuple(want.layers[1:]) != src_spec or want.layers[0] != got[0].in_features:
            raise ConfigError(f"--init-from {source}: actor layers {[got[0].in_features, *src_spec]} do not match "
                              f"the config's {list(want.layers)}")
        with torch.no_grad():
            for group in _live_actor_linears(self.model):
                for dst, src in zip(group, src_linears):
                    dst.weight.copy_(src.weight)
                    dst.bias.copy_(src.bias)
        if normalizes:
            venv.obs_rms.mean = np.array(ctrl.normalization.mean, dtype=np.float64)
            venv.obs_rms.var = np.array(ctrl.normalization.var, dtype=np.float64)
            venv.obs_rms.count = 1e6  # the source's statistics, not washed out by the first batches

    def close(self) -> None:
        self.episodes.flush()
        self.venv.close()


def train_sb3(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, options: RunOptions) -> dict[str, Any]:
    """Train ``cfg`` with Stable-Baselines3 into the run folder ``out``; returns the run summary."""
    if cfg.warm_start is not None and options.init_from is not None:
        raise ConfigError(f"{config_path}: warm_start and --init-from both set the starting policy; use one")
    run = Run.open(cfg, config_path, seed, out, options)
    torch.set_num_threads(cfg.torch_threads)
    # Seeds: env k of segment s gets seed + k + 1000 s, so a resumed run does not replay
    # the first segment's episodes; the model (torch, numpy, action noise) gets ``seed``.
    env_seed = int(seed) + 1000 * (run.segment - 1)
    set_random_seed(env_seed)
    venv = _normalized(make_train_vec_env(cfg, env_seed), cfg, run.ckpt)
    model = _model(cfg, config_path, seed, venv, run.ckpt)
    if run.ckpt is None and cfg.warm_start is not None:
        # Behaviour cloning + DAgger of the scripted expert (in the training env, its wrappers too); the
        # time counts in the run's wall-clock. The warm-started model is kept in warm_start/.
        run.meta["warm_start"] = warm_start_ppo(
            model, venv, cfg.warm_start, functools.partial(make_env, cfg.env_id, cfg.env_kwargs, cfg.wrappers),
            int(seed), out=out, gamma=float(cfg.hyperparams.get("gamma", 0.99)), verbose=options.verbose)
        save_model_dir(model, out / "warm_start", {**run.policy_meta, "model": "warm_start", "steps": 0})
        write_json_atomic(out / "run.json", run.meta)
    model.set_logger(configure(str(out / "logs" / f"segment_{run.segment}"), ["csv", "tensorboard"]))
    return run.train(SB3Learner(model, venv, run))
