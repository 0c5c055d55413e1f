"""The Stable-Baselines3 learner's callbacks: episode logging, and the hand-over of each env step to the run
harness (which evaluates, checkpoints and stops).

All step counts are total env steps (``model.num_timesteps``), whatever ``n_envs``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from .runlog import PLANAR_TASK, TrainingTask, append_rows
from .runstate import RunState


class EpisodeLogger(BaseCallback):
    """Per-episode CSV (``episodes.csv``) and TensorBoard means of return, length, the task's RMS tracking
    error (the planar robot's x error, the velocity task's v error) and each reward term's episode sum."""

    def __init__(self, csv_path: Path, state: RunState, task: TrainingTask = PLANAR_TASK) -> None:
        super().__init__()
        self.csv_path = Path(csv_path)
        self.state = state
        self.task = task
        self._rows: list[dict[str, Any]] = []

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._sums = [dict.fromkeys(self.task.reward_terms, 0.0) for _ in range(n)]
        self._sq_err = [0.0] * n
        self._steps = [0] * n

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        dones = self.locals["dones"]
        terms, error, rms = self.task.reward_terms, self.task.episode_error, self.task.episode_rms
        for i, info in enumerate(infos):
            sums = self._sums[i]
            for k in terms:
                if k in info:
                    sums[k] += float(info[k])
            if error in info:
                self._sq_err[i] += float(info[error]) ** 2
            self._steps[i] += 1
            if dones[i]:
                ep = info.get("episode", {})
                self.state.episodes += 1
                row = {"episode": self.state.episodes, "timesteps": self.num_timesteps,
                       "wall_s": round(self.state.wall_s, 2),
                       "return": float(ep.get("r", math.nan)), "length": int(ep.get("l", self._steps[i])),
                       "terminated": int(not info.get("TimeLimit.truncated", False)),
                       rms: math.sqrt(self._sq_err[i] / max(self._steps[i], 1)), **sums}
                self._rows.append(row)
                for k in ("return", "length", rms, *terms):
                    self.logger.record_mean(f"episode/{k}", row[k])
                self.logger.record("episode/count", self.state.episodes)
                self._sums[i] = dict.fromkeys(terms, 0.0)
                self._sq_err[i] = 0.0
                self._steps[i] = 0
        if len(self._rows) >= 50:
            self.flush()
        return True

    def flush(self) -> None:
        if self._rows:
            append_rows(self.csv_path, self.task.episode_fields, self._rows)
            self._rows = []

    def _on_training_end(self) -> None:
        self.flush()


class RunCallback(BaseCallback):
    """Hands each env step to the run harness (:meth:`~ewip_bullet.training.harness.Run.after_steps`:
    evaluations, checkpoints, the wall-clock limit) and logs each evaluation's figures to TensorBoard."""

    def __init__(self, run) -> None:
        super().__init__()
        self.run = run

    def _on_step(self) -> bool:
        before = self.run.last_evaluation
        stop = self.run.after_steps(self.num_timesteps)
        res = self.run.last_evaluation
        if res is not before:
            for k in ("return", *self.run.task.success_figures, "success", "fell"):
                self.logger.record(f"eval/{k}", res[k])
        return not stop
