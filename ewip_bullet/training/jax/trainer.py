"""``ewip train`` with ``learner: jax``: the jitted learner, driven by the run harness
(:mod:`ewip_bullet.training.harness`) as the Stable-Baselines3 learner is.

The run trains in jitted chunks (a chunk is as many learner iterations as fit in the smaller of
``eval_freq`` and ``checkpoint_freq``); between chunks, in Python: the finished episodes go to
``episodes.csv`` and the harness evaluates (the actor written as a data-only policy folder, ``eval_model/``,
and run on the paper trajectory **in PyBullet**, as the SB3 learner's model is) and checkpoints. The run
folder is the SB3 learner's, with two differences:

* ``best_model/``, ``first_success/``, ``best_success/`` and ``final_model/`` are data-only policy folders
  (``policy.json``, ``actor.safetensors``, ``policy.onnx``): the evaluated model is the shipped format;
* a checkpoint holds ``learner.npz``: every array of the learner's state (networks, optimisers,
  normalisation statistics, the robots' states, the replay buffer, the random key), so ``--resume``
  continues the very computation the run was doing.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ...controllers.policy import ActorSpec, Normalization, PolicyController, load_policy, save_policy
from ...envs import ENV_IDS, EWIP2_ENV_IDS
from ..checkpoint import replace_folder, write_checkpoint
from ..config import ConfigError, TrainConfig
from ..env_factory import with_trajectory
from ..harness import Run, RunOptions, normalization_mismatch
from ..runlog import TrainingTask
from ..runstate import RunState
from .common import actor_state_dict, layers_from_state_dict
from .settings import build_settings, make_learner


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
    """The training env of a config, with ``n_envs`` robots: :class:`~ewip_bullet.envs.jax_env.JaxEWIPEnv` (the
    planar robot), or :class:`~ewip_bullet.envs.jax_ewip2_env.JaxEWIP2Env` (the two-wheeled robot's velocity task)."""
    try:
        if cfg.env_id in EWIP2_ENV_IDS:
            from ...envs.jax_ewip2_env import JaxEWIP2Env  # imports jax

            return JaxEWIP2Env(cfg.n_envs, bank_seed=bank_seed, **{**EWIP2_ENV_IDS[cfg.env_id], **cfg.env_kwargs})
        from ...envs.jax_env import JaxEWIPEnv  # imports jax

        kwargs = with_trajectory({**ENV_IDS[cfg.env_id], **cfg.env_kwargs})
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
    return replace_folder(folder, lambda tmp: save_policy(tmp, actor_spec(learner, layers), actor_state_dict(layers),
                                                          normalization_of(learner, st), meta))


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

def actor_from(learner, st, ctrl: PolicyController, source: Path):
    """``st`` with the actor (and the observation statistics) of ``ctrl``, a policy that
    :func:`~ewip_bullet.training.harness.init_source` checked: its normalisation and layer sizes must match."""
    import jax.numpy as jnp
    import torch  # the policy's actor is a torch module

    if learner.s.norm_obs != (ctrl.normalization is not None):
        raise normalization_mismatch(source, ctrl.normalization is not None, learner.s.norm_obs)
    src = layers_from_state_dict({k: v.detach().numpy() for k, v in ctrl.policy.net.state_dict().items()
                                  if isinstance(v, torch.Tensor)})
    want = learner.actor_layers(st)
    if [tuple(l["w"].shape) for l in src] != [tuple(l["w"].shape) for l in want]:
        raise ConfigError(f"--init-from {source}: actor layers {[l['w'].shape for l in src]} do not match the "
                          f"config's {[tuple(l['w'].shape) for l in want]}")
    layers = [{"w": jnp.asarray(l["w"]), "b": jnp.asarray(l["b"])} for l in src]
    if learner.algo == "sac":  # the mean head; the log-std head keeps its initialisation
        last, n_act = st.actor[-1], learner.action_dim
        layers[-1] = {"w": last["w"].at[:, :n_act].set(layers[-1]["w"]),
                      "b": last["b"].at[:n_act].set(layers[-1]["b"])}
    st = st._replace(actor=layers)
    if hasattr(st, "actor_target") and learner.algo != "sac":
        st = st._replace(actor_target=[{k: jnp.copy(v) for k, v in l.items()} for l in layers])
    if ctrl.normalization is not None:
        n = ctrl.normalization
        st = st._replace(obs_stats=st.obs_stats._replace(mean=jnp.asarray(n.mean, st.obs_stats.mean.dtype),
                                                         var=jnp.asarray(n.var, st.obs_stats.var.dtype),
                                                         count=jnp.asarray(1e6, st.obs_stats.count.dtype)))
    return st


# ----------------------------------------------------------------------------- the run

def _episode_rows(records: dict[str, Any], base_steps: int, n_envs: int, state: RunState,
                  task: TrainingTask) -> list[dict[str, Any]]:
    """``episodes.csv`` rows of the episodes that ended in a chunk, in step order (``task``'s columns)."""
    done = np.asarray(records["done"]).reshape(-1, n_envs)
    if not done.any():
        return []
    get = {k: np.asarray(records[k]).reshape(done.shape) for k in ("return", "length", "terminated", "rms_x")}
    get["terms"] = np.asarray(records["terms"]).reshape(done.shape + (-1,))
    rows = []
    wall = round(state.wall_s, 2)
    for t, i in zip(*np.nonzero(done)):
        state.episodes += 1
        rows.append({"episode": state.episodes, "timesteps": base_steps + (int(t) + 1) * n_envs, "wall_s": wall,
                     "return": float(get["return"][t, i]), "length": int(get["length"][t, i]),
                     "terminated": int(get["terminated"][t, i]), task.episode_rms: float(get["rms_x"][t, i]),
                     **dict(zip(task.reward_terms, (float(v) for v in get["terms"][t, i])))})
    return rows


class JaxLearner:
    """The jitted learner's state, as the harness drives it (:class:`~ewip_bullet.training.harness.Learner`)."""

    #: A step that raised leaves no state to save: its input buffers were donated to it.
    saves_after_failure = False

    def __init__(self, learner, st, run: Run) -> None:
        self.learner, self.st, self.out, self.state = learner, st, run.out, run.state

    @property
    def steps(self) -> int:
        return int(self.st.steps)

    def learn(self, run: Run) -> None:
        import jax

        cfg, per_iter = run.cfg, self.learner.steps_per_iteration
        # (capped by the budget: a run shorter than its eval and checkpoint periods stops at its budget)
        chunk = max(1, math.ceil(min(cfg.eval_freq, cfg.checkpoint_freq, cfg.n_timesteps) / per_iter))
        run_chunk = jax.jit(self.learner.train_iterations, static_argnums=1, donate_argnums=0)
        if run.options.verbose:
            print(f"[train] jax {cfg.algo}: {cfg.n_envs} robots, {chunk} iterations ({chunk * per_iter} env steps) "
                  f"per jitted chunk; compiling", flush=True)
        steps = self.steps
        while steps < cfg.n_timesteps:
            self.st, records = run_chunk(self.st, chunk)
            rows = _episode_rows(records, steps, cfg.n_envs, self.state, run.task)
            steps = self.steps
            run.log_episodes(rows)
            if run.after_steps(steps):
                break

    def controller(self, meta: dict[str, Any]) -> PolicyController:
        """The actor as the shipped policy runs it: written as a policy folder (``eval_model/``), read back."""
        return load_policy(save_actor(self.out / "eval_model", self.learner, self.st, meta))

    def save_model(self, folder: Path, meta: dict[str, Any]) -> None:
        save_actor(folder, self.learner, self.st, meta)

    def save_checkpoint(self) -> None:
        save_learner_checkpoint(self.out, self.st, self.state)

    def start_from(self, ctrl: PolicyController, source: Path) -> None:
        self.st = actor_from(self.learner, self.st, ctrl, source)

    def close(self) -> None:
        pass


def train_jax(cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, options: RunOptions) -> dict[str, Any]:
    """Train ``cfg`` (``learner: jax``) into the run folder ``out``; returns the run summary."""
    import jax

    use_compilation_cache()
    env = make_jax_env(cfg)  # everything a config can get wrong fails here, before the run folder exists
    learner = learner_for(cfg, env)
    run = Run.open(cfg, config_path, seed, out, options)
    template = jax.jit(learner.init)(jax.random.key(int(seed)))  # jitted: eager init compiles op by op
    st = template if run.ckpt is None else load_learner_checkpoint(run.ckpt, template)
    return run.train(JaxLearner(learner, st, run))
