"""One run harness for both learners.

A learner (:class:`Learner`: Stable-Baselines3 in :mod:`.sb3`, the jitted one in :mod:`.jax.trainer`)
learns, saves its model and checkpoints, and gives its model as a controller; the harness owns the rest of
a run: the run folder and ``run.json`` (:mod:`.runfolder`), ``--init-from``'s checks, when to evaluate and
checkpoint, the evaluation of the env's task (:func:`~.runlog.training_task`: the paper trajectory through the
runner with the eval table's metrics, or the two-wheeled robot's command suite) and ``evaluations.csv``, the best models (``best_model``, ``first_success``,
``best_success``), the wall-clock limit, SIGTERM, the run's final status and the summary (:mod:`.summary`).
"""

from __future__ import annotations

import contextlib
import signal
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Protocol

from ..controllers.policy import PolicyController, load_policy
from .config import ConfigError, TrainConfig
from .export import export_policy
from .runfolder import OpenedRun, close_run, open_run
from .runlog import append_rows, training_task
from .summary import report, write_summary

#: Env options that change what an observation means: a source policy must have the config's.
_OBSERVATION_OPTIONS = ("relative_observation", "reference_preview", "integral_error")


class Learner(Protocol):
    """What a learner gives the harness. ``steps``: env steps learned so far (resumed ones included)."""

    #: Whether the model may still be saved after the learner raised (the jitted learner's state is then
    #: gone: its buffers were donated to the step that failed).
    saves_after_failure: bool

    @property
    def steps(self) -> int: ...

    def learn(self, run: "Run") -> None:
        """Learn up to the config's ``n_timesteps``, calling :meth:`Run.after_steps` as the steps pass and
        stopping when it says so."""

    def controller(self, meta: dict[str, Any]) -> PolicyController:
        """The model as it stands, as the deterministic controller the evaluation runs (``meta``: its
        provenance, :meth:`Run.model_meta`)."""

    def save_model(self, folder: Path, meta: dict[str, Any]) -> None:
        """Write the model into ``folder`` (replacing it whole), with its actor as a data-only policy."""

    def save_checkpoint(self) -> None:
        """Write a checkpoint that ``--resume`` continues from (:func:`~.checkpoint.write_checkpoint`)."""

    def start_from(self, ctrl: PolicyController, source: Path) -> None:
        """Start the actor (and the observation statistics) from ``ctrl``, checked by :func:`init_source`."""

    def close(self) -> None:
        """Flush what the learner buffers and release its envs."""


@dataclass
class RunOptions:
    """``ewip train``'s options that are not the config's."""

    resume: bool = False
    init_from: str | Path | None = None
    trust_pickle: bool = False
    max_minutes: float | None = None
    verbose: int = 1
    progress_bar: bool | None = None


@contextlib.contextmanager
def init_source(source: str | Path, env_kwargs: dict[str, Any] | None, control_dt: float | None,
                trust_pickle: bool = False) -> Iterator[tuple[Path, PolicyController]]:
    """``--init-from``'s source as a loaded controller (either learner): a data-only policy folder, or a run
    folder (its best_success, else final_model, else best_model, exported first: the project's own run).
    Checks what must match whatever the learner: the control period and the observation options."""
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


def normalization_mismatch(source: Path, trained_with: bool, runs_with: bool) -> ConfigError:
    """``--init-from``'s error where the source and the config differ in observation normalisation."""
    return ConfigError(f"--init-from {source}: the policy was trained {'with' if trained_with else 'without'} "
                       f"observation normalisation, the config runs {'with' if runs_with else 'without'}")


def _raise_interrupt(signum, frame):  # pragma: no cover - exercised by `kill`
    raise KeyboardInterrupt


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (plain ``kill``) ends the run like Ctrl-C: a last checkpoint and the metadata. Signals reach
    only the main thread, so elsewhere (a study's worker thread) nothing changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class Run:
    """A run being trained into its folder: :meth:`open` it, build the learner (resuming ``ckpt``), then
    :meth:`train`."""

    def __init__(self, cfg: TrainConfig, seed: int, out: Path, opened: OpenedRun, options: RunOptions) -> None:
        self.cfg, self.seed, self.out, self.options = cfg, int(seed), Path(out), options
        self.task = training_task(cfg.env_id)   # what this env's runs log and how they are judged
        self.meta, self.state, self.ckpt = opened.meta, opened.state, opened.ckpt
        self.done_steps, self.segment, self.env_info = opened.done_steps, opened.segment, opened.env_info
        #: What the data-only actor of each saved model records.
        self.policy_meta = {"algo": cfg.algo, "learner": cfg.learner, "env_id": cfg.env_id,
                            "env_kwargs": cfg.env_kwargs, "control_dt": opened.env_info.get("control_dt"),
                            "physics_dt": opened.env_info.get("physics_dt", 1e-3),
                            "error_history": opened.env_info.get("error_history", 0), "seed": self.seed}
        self.last_evaluation: dict[str, Any] | None = None
        self._learner: Learner | None = None
        self._next_eval = (self.done_steps // cfg.eval_freq + 1) * cfg.eval_freq
        self._next_ckpt = (self.done_steps // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq

    @classmethod
    def open(cls, cfg: TrainConfig, config_path: str | Path, seed: int, out: Path, options: RunOptions) -> "Run":
        """Start or resume the run folder (:func:`~.runfolder.open_run`)."""
        return cls(cfg, seed, out, open_run(cfg, config_path, seed, out, options.resume, options.trust_pickle),
                   options)

    def model_meta(self, name: str, steps: int) -> dict[str, Any]:
        """The provenance a saved model's ``policy.json`` records."""
        return {**self.policy_meta, "model": name, "steps": int(steps), "episodes": self.state.episodes,
                "wall_clock_s": round(self.state.wall_s, 2)}

    def log_episodes(self, rows: list[dict[str, Any]]) -> None:
        """Append finished training episodes to ``episodes.csv``."""
        append_rows(self.out / "episodes.csv", self.task.episode_fields, rows)

    # ----------------------------------------------------------------------------- while learning

    def after_steps(self, steps: int) -> bool:
        """The learner has learned ``steps`` env steps: evaluate and checkpoint when due. True: stop (a
        success with ``stop_on_success``, or the wall-clock limit)."""
        cfg, learner = self.cfg, self._learner
        stop = False
        if steps >= self._next_eval:
            self._next_eval = (steps // cfg.eval_freq + 1) * cfg.eval_freq
            stop = self._evaluate(learner, steps)
        if steps >= self._next_ckpt:
            self._next_ckpt = (steps // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq
            learner.save_checkpoint()
        limit = self.options.max_minutes
        if not stop and limit is not None and self.state.wall_s >= 60.0 * limit:
            print(f"[limit] wall-clock limit {limit:.1f} min reached", flush=True)
            stop = True
        return stop

    def _evaluate(self, learner: Learner, steps: int) -> bool:
        """Evaluate the model (the task's evaluation: the paper trajectory, or the command suite) in PyBullet,
        log it, keep the best models. True: stop."""
        state, cfg, task = self.state, self.cfg, self.task
        controller = learner.controller(self.model_meta("eval_model", steps))
        res = task.evaluate(controller, cfg.env_id, cfg.env_kwargs, cfg.eval_episodes)
        res = self.last_evaluation = {"timesteps": steps, "episodes": state.episodes,
                                      "wall_s": round(state.wall_s, 2), **res}
        append_rows(self.out / "evaluations.csv", task.eval_fields, [res])
        keep = []
        if state.best_eval is None or res["return"] > state.best_eval["return"]:
            state.best_eval = res
            keep.append("best_model")
        if res["success"]:
            if state.first_success is None:
                state.first_success = res
                keep.append("first_success")
            if state.best_success is None or task.success_key(res) < task.success_key(state.best_success):
                state.best_success = res
                keep.append("best_success")
        for name in keep:
            learner.save_model(self.out / name, self.model_meta(name, steps))
        if self.options.verbose:
            figures = " ".join(f"{k}={res[k]:+.3f}" for k in task.success_figures)
            print(f"[eval] steps={res['timesteps']} episodes={res['episodes']} wall={res['wall_s']:.0f}s "
                  f"return={res['return']:.2f} len={res['length']} fell={res['fell']} {figures} "
                  f"success={res['success']}", flush=True)
        if cfg.stop_on_success and res["success"]:
            print("[eval] success: stopping (stop_on_success)", flush=True)
            return True
        return False

    # ----------------------------------------------------------------------------- the run

    def train(self, learner: Learner) -> dict[str, Any]:
        """Train ``learner`` (started from ``--init-from`` in a new run) to the end, a stop or an interrupt;
        write the final model, ``run.json`` and the summary, which it returns."""
        self._learner = learner
        if self.ckpt is None and self.options.init_from is not None:
            self._start_from(learner, self.options.init_from)
        status = "finished"
        with sigterm_as_interrupt():
            try:
                learner.learn(self)
                if learner.steps < self.cfg.n_timesteps:
                    status = "stopped"   # stop_on_success or the wall-clock limit
            except KeyboardInterrupt:
                status = "interrupted"
                print("[train] interrupted: saving a checkpoint", flush=True)
            except Exception as err:  # the record must not say finished: a study would skip the run as done
                status = "failed"
                self.meta["error"] = f"{type(err).__name__}: {err}"
                raise
            finally:
                self._close(learner, status)
        summary = write_summary(self.out)
        if self.options.verbose:
            report(summary, status)
        return summary

    def _start_from(self, learner: Learner, init_from: str | Path) -> None:
        with init_source(init_from, self.cfg.env_kwargs, self.env_info.get("control_dt"),
                         self.options.trust_pickle) as (source, ctrl):
            learner.start_from(ctrl, source)
            self.meta["init_from"] = {"path": str(init_from), "variant": ctrl.meta.get("variant"),
                                      "git_commit": ctrl.meta.get("git_commit")}
        print(f"[train] actor initialised from {init_from}", flush=True)

    def _close(self, learner: Learner, status: str) -> None:
        if status != "failed" or learner.saves_after_failure:
            learner.save_checkpoint()
            learner.save_model(self.out / "final_model", self.model_meta("final_model", learner.steps))
        close_run(self.out, self.meta, self.state, learner.steps, status)
        learner.close()
