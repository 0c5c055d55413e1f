"""Training callbacks: episode logging, evaluation on the paper trajectory,
atomic checkpoints, a wall-clock limit.

All step counts are total env steps (``model.num_timesteps``), whatever ``n_envs``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

from stable_baselines3.common.callbacks import BaseCallback

from ..task import SUCCESS_TOLERANCE
from .runlog import (
    EPISODE_FIELDS,
    EVAL_FIELDS,
    REWARD_TERMS,
    _append_rows,
    evaluate_paper,
    success_key,
)
from .runstate import RunState


class EpisodeLogger(BaseCallback):
    """Per-episode CSV (``episodes.csv``) and TensorBoard means of return, length,
    RMS x-tracking error and each reward term's episode sum."""

    def __init__(self, csv_path: Path, state: RunState) -> None:
        super().__init__()
        self.csv_path = Path(csv_path)
        self.state = state
        self._rows: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._sums = [dict.fromkeys(REWARD_TERMS, 0.0) for _ in range(n)]
        self._sq_err = [0.0] * n
        self._steps = [0] * n

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        dones = self.locals["dones"]
        for i, info in enumerate(infos):
            sums = self._sums[i]
            for k in REWARD_TERMS:
                if k in info:
                    sums[k] += float(info[k])
            if "tracking_error_x" in info:
                self._sq_err[i] += float(info["tracking_error_x"]) ** 2
            self._steps[i] += 1
            if dones[i]:
                ep = info.get("episode", {})
                self.state.episodes += 1
                row = {"episode": self.state.episodes, "timesteps": self.num_timesteps,
                       "wall_s": round(self.state.wall_s, 2),
                       "return": float(ep.get("r", math.nan)), "length": int(ep.get("l", self._steps[i])),
                       "terminated": int(not info.get("TimeLimit.truncated", False)),
                       "tracking_rms_x": math.sqrt(self._sq_err[i] / max(self._steps[i], 1)), **sums}
                self._rows.append(row)
                for k in ("return", "length", "tracking_rms_x", *REWARD_TERMS):
                    self.logger.record_mean(f"episode/{k}", row[k])
                self.logger.record("episode/count", self.state.episodes)
                self._sums[i] = dict.fromkeys(REWARD_TERMS, 0.0)
                self._sq_err[i] = 0.0
                self._steps[i] = 0
        if len(self._rows) >= 50:
            self.flush()
        return True

    def flush(self) -> None:
        if self._rows:
            _append_rows(self.csv_path, EPISODE_FIELDS, self._rows)
            self._rows = []

    def _on_training_end(self) -> None:
        self.flush()


class PaperEval(BaseCallback):
    """Every ``eval_freq`` steps, run the deterministic policy once on the paper
    trajectory (no reset noise) and log the result; keep the best models.

    Success is :func:`ewip_bullet.task.is_success` (no fall, final |x − goal| within
    :data:`~ewip_bullet.task.SUCCESS_TOLERANCE`); with ``eval_episodes > 1`` the first episode starts
    from rest and the others from the env's start noise, and success needs every one.
    Saved: ``best_model`` (highest eval return), ``first_success`` (the first
    successful evaluation) and ``best_success`` (among successful evaluations, those
    ending within half the tolerance first, then the lowest RMS x-tracking error), each a folder with ``model.zip``,
    ``normalization.json`` when used and, given ``policy_meta``, the actor as a data-only policy
    (:func:`~ewip_bullet.training.checkpoint.save_model_dir`).
    """

    def __init__(self, eval_env_fn: Callable[[], Any], run_dir: Path, state: RunState, eval_freq: int,
                 episode_logger: EpisodeLogger | None = None, stop_on_success: bool = False,
                 eval_episodes: int = 1, verbose: int = 1, policy_meta: dict[str, Any] | None = None) -> None:
        super().__init__(verbose)
        self.policy_meta = policy_meta
        self.eval_env_fn = eval_env_fn
        self.run_dir = Path(run_dir)
        self.state = state
        self.eval_freq = int(eval_freq)
        self.episode_logger = episode_logger
        self.stop_on_success = stop_on_success
        self.goal_tol = SUCCESS_TOLERANCE
        self.eval_episodes = int(eval_episodes)
        self._env = None
        self._next = None

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq

    def evaluate(self) -> dict[str, Any]:
        from stable_baselines3.common.vec_env import VecNormalize

        # A fresh env (and so a fresh PyBullet world) each time, as the runner and the
        # tests use, so that an evaluation's success carries over to them exactly.
        env = self.eval_env_fn()
        try:
            return self._run(env, VecNormalize)
        finally:
            env.close()

    def _run(self, env, VecNormalize) -> dict[str, Any]:
        venv = self.model.get_env()
        norm = venv if isinstance(venv, VecNormalize) else None

        def act(obs):
            o = norm.normalize_obs(obs[None]) if norm is not None else obs[None]
            return self.model.predict(o, deterministic=True)[0][0]

        res = evaluate_paper(env, act, self.eval_episodes)
        return {"timesteps": self.num_timesteps, "episodes": self.state.episodes,
                "wall_s": round(self.state.wall_s, 2), **res}

    def _success_key(self, res: dict[str, Any]) -> tuple[bool, float]:
        return success_key(res)

    def _save(self, name: str) -> None:
        from .checkpoint import save_model_dir

        meta = None if self.policy_meta is None else {**self.policy_meta, "model": name, "steps": self.num_timesteps,
                                                      "episodes": self.state.episodes}
        save_model_dir(self.model, self.run_dir / name, meta)

    def _on_step(self) -> bool:
        if self.num_timesteps < self._next:
            return True
        self._next = (self.num_timesteps // self.eval_freq + 1) * self.eval_freq
        res = self.evaluate()
        _append_rows(self.run_dir / "evaluations.csv", EVAL_FIELDS, [res])
        for k in ("return", "tracking_rms_x", "final_error_x", "success", "fell"):
            self.logger.record(f"eval/{k}", res[k])
        st = self.state
        if st.best_eval is None or res["return"] > st.best_eval["return"]:
            st.best_eval = res
            self._save("best_model")
        if res["success"]:
            if st.first_success is None:
                st.first_success = res
                self._save("first_success")
            if st.best_success is None or self._success_key(res) < self._success_key(st.best_success):
                st.best_success = res
                self._save("best_success")
        if self.verbose:
            print(f"[eval] steps={res['timesteps']} episodes={res['episodes']} wall={res['wall_s']:.0f}s "
                  f"return={res['return']:.2f} len={res['length']} fell={res['fell']} "
                  f"final_err={res['final_error_x']:+.3f} rms={res['tracking_rms_x']:.3f} "
                  f"success={res['success']}", flush=True)
        if self.stop_on_success and res["success"]:
            print("[eval] success: stopping (stop_on_success)", flush=True)
            return False
        return True

class Checkpointer(BaseCallback):
    """Every ``freq`` env steps, an atomic checkpoint (see :mod:`.checkpoint`)."""

    def __init__(self, run_dir: Path, state: RunState, freq: int, episode_logger: EpisodeLogger) -> None:
        super().__init__()
        self.run_dir = Path(run_dir)
        self.state = state
        self.freq = int(freq)
        self.episode_logger = episode_logger
        self._next = None

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.freq + 1) * self.freq

    def save(self) -> Path:
        from .checkpoint import save_checkpoint

        self.episode_logger.flush()
        return save_checkpoint(self.model, self.run_dir, self.state)

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = (self.num_timesteps // self.freq + 1) * self.freq
            self.save()
        return True


class WallClockLimit(BaseCallback):
    """Stop training once the run's total wall-clock time passes ``minutes``."""

    def __init__(self, state: RunState, minutes: float) -> None:
        super().__init__()
        self.state, self.limit = state, 60.0 * minutes

    def _on_step(self) -> bool:
        if self.state.wall_s >= self.limit:
            print(f"[limit] wall-clock limit {self.limit / 60:.1f} min reached", flush=True)
            return False
        return True
