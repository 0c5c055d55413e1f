"""The Stable-Baselines3 learner's callbacks: episode logging, and the hand-over of each env step to the run
harness (which evaluates, checkpoints and stops).

All step counts are total env steps (``model.num_timesteps``), whatever ``n_envs``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from .runlog import EPISODE_FIELDS, REWARD_TERMS, append_rows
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
            append_rows(self.csv_path, EPISODE_FIELDS, self._rows)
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
            for k in ("return", "tracking_rms_x", "final_error_x", "success", "fell"):
                self.logger.record(f"eval/{k}", res[k])
        return not stop
