"""Training callbacks: episode logging, evaluation on the paper trajectory,
atomic checkpoints, a wall-clock limit.

All step counts are total env steps (``model.num_timesteps``), whatever ``n_envs``.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

#: Reward terms the env reports in ``info`` each step; episode sums are logged.
REWARD_TERMS = ("cost_theta", "cost_theta_dot", "cost_action", "cost_x_error", "cost_z_error",
                "cost_velocity_error", "cost_total", "reward_alive", "reward_penalty")

EPISODE_FIELDS = ("episode", "timesteps", "wall_s", "return", "length", "terminated", "tracking_rms_x",
                  *REWARD_TERMS)
EVAL_FIELDS = ("timesteps", "episodes", "wall_s", "return", "length", "fell", "final_error_x",
               "tracking_rms_x", "success")


def write_json_atomic(path: Path, data: Any) -> None:
    """Write JSON to ``path`` through a temporary file and ``os.replace`` (never half-written)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(data, f, indent=2, sort_keys=False, default=_json_default)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return repr(o)


class RunState:
    """Counters shared by the callbacks and saved in every checkpoint."""

    def __init__(self, wall_before: float = 0.0, episodes: int = 0) -> None:
        self.wall_before = float(wall_before)   # wall-clock seconds of earlier segments (before --resume)
        self.t_start = time.monotonic()
        self.episodes = int(episodes)
        self.first_success: dict[str, Any] | None = None
        self.best_eval: dict[str, Any] | None = None
        self.best_success: dict[str, Any] | None = None

    @property
    def wall_s(self) -> float:
        return self.wall_before + (time.monotonic() - self.t_start)

    def to_dict(self) -> dict[str, Any]:
        return {"wall_s": self.wall_s, "episodes": self.episodes, "first_success": self.first_success,
                "best_eval": self.best_eval, "best_success": self.best_success}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "RunState":
        s = cls(d.get("wall_s", 0.0), d.get("episodes", 0))
        s.first_success, s.best_eval, s.best_success = d.get("first_success"), d.get("best_eval"), d.get("best_success")
        return s


def _append_rows(path: Path, fields: tuple[str, ...], rows: list[dict[str, Any]]) -> None:
    new = not path.exists() or path.stat().st_size == 0
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        if new:
            w.writeheader()
        w.writerows(rows)
        f.flush()


def truncate_csv(path: Path, keep: Callable[[dict[str, str]], bool]) -> None:
    """Drop the rows of a CSV log that ``keep`` rejects (work after the checkpoint a resume restarts from)."""
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
        fields = rows[0].keys() if rows else None
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        if fields:
            w = csv.DictWriter(f, fieldnames=list(fields))
            w.writeheader()
            w.writerows(r for r in rows if keep(r))
    os.replace(tmp, path)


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

    Success = no fall for the whole episode and ``|x_ref − x| < goal_tol`` at the end.
    Saved: ``best_model`` (highest eval return), ``first_success`` (the first
    successful evaluation) and ``best_success`` (among successful evaluations, those
    ending within half the tolerance first, then the lowest RMS x-tracking error), each a folder with ``model.zip`` and, when used,
    ``vecnormalize.pkl``.
    """

    def __init__(self, eval_env_fn: Callable[[], Any], run_dir: Path, state: RunState, eval_freq: int,
                 episode_logger: EpisodeLogger | None = None, stop_on_success: bool = False,
                 goal_tol: float = 0.10, verbose: int = 1) -> None:
        super().__init__(verbose)
        self.eval_env_fn = eval_env_fn
        self.run_dir = Path(run_dir)
        self.state = state
        self.eval_freq = int(eval_freq)
        self.episode_logger = episode_logger
        self.stop_on_success = stop_on_success
        self.goal_tol = goal_tol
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
        obs, _ = env.reset(seed=0)
        total, n, sq, fell, err = 0.0, 0, 0.0, False, math.nan
        while True:
            o = norm.normalize_obs(obs[None]) if norm is not None else obs[None]
            action, _ = self.model.predict(o, deterministic=True)
            obs, r, term, trunc, info = env.step(action[0])
            total += float(r)
            n += 1
            err = float(info.get("tracking_error_x", math.nan))
            sq += err * err
            if term or trunc:
                fell = bool(term)
                break
        rms = math.sqrt(sq / max(n, 1))
        success = (not fell) and abs(err) < self.goal_tol
        return {"timesteps": self.num_timesteps, "episodes": self.state.episodes, "wall_s": round(self.state.wall_s, 2),
                "return": total, "length": n, "fell": int(fell), "final_error_x": err, "tracking_rms_x": rms,
                "success": int(success)}

    def _success_key(self, res: dict[str, Any]) -> tuple[bool, float]:
        """Order of successful evaluations for ``best_success``: ending within half the goal
        tolerance first (a margin against a marginal pass), then the lowest RMS x error."""
        return (abs(res["final_error_x"]) >= 0.5 * self.goal_tol, res["tracking_rms_x"])

    def _save(self, name: str) -> None:
        from .checkpoint import save_model_dir

        save_model_dir(self.model, self.run_dir / name)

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

    def __init__(self, run_dir: Path, state: RunState, freq: int, episode_logger: EpisodeLogger,
                 meta: Callable[[], dict[str, Any]] | None = None) -> None:
        super().__init__()
        self.run_dir = Path(run_dir)
        self.state = state
        self.freq = int(freq)
        self.episode_logger = episode_logger
        self.meta = meta
        self._next = None

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.freq + 1) * self.freq

    def save(self) -> Path:
        from .checkpoint import save_checkpoint

        self.episode_logger.flush()
        return save_checkpoint(self.model, self.run_dir, self.state, extra=self.meta() if self.meta else None)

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
