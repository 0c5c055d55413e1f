"""``ewip tune``: hyperparameter search on Ray Tune, with Optuna's TPE sampler and an ASHA scheduler.

    ewip tune TUNE.yaml --out DIR [--only VARIANT] [--address ADDR] [--max-concurrent N]
                                  [--history TRIALS.csv] [--write-best FOLDER] [--report] [--dry-run]

RL Zoo's practice (Optuna with pruning) on the engine ``ewip study`` uses. A tune file::

    name: paper_tuned
    trials: 48                 # per variant: every variant gets the same number and the same rungs
    sampler_seed: 0            # TPE's seed (recorded)
    train_seed: 1000           # the training seed of every trial (the seed runs use 0..9: never one of these)
    reduction_factor: 3        # ASHA: a trial goes on past a rung if it is in the best 1/3 there
    grace_fraction: 0.1111     # the first rung, as a fraction of the budget (rungs 1/9, 1/3, 1)
    judge: {starts: 8, seed_base: 20000}   # the final judgement: PyBullet, perturbed starts
    variants:
      ppo_eh:
        config: ../configs/ppo_eh_tuned_fast.yaml   # relative to this file; its n_timesteps is the budget
        space: ../spaces/ppo.yaml                   # the search space, per algorithm
        overrides: {ppo: {eval_freq: 500000}}       # optional, merged over the config

A search space (``train/spaces/<algo>.yaml``) maps a setting's key path to a distribution
(:mod:`ewip_bullet.experiments.space`). The tune file's schema and loading are
:mod:`~ewip_bullet.experiments.tune_spec`, the trials table :mod:`~ewip_bullet.experiments.trials`, the summary,
figures, page and best configs :mod:`~ewip_bullet.experiments.tune_report`.

Each trial is an ordinary training run (``ewip train`` in a subprocess, in ``DIR/<variant>/<hash>/``,
named by its settings' hash): its intermediate results are the training evaluations it reports on
the paper trajectory (``evaluations.csv``), its final result the PyBullet judgement of its exported
model (``best_success``, else ``final_model``) from ``judge.starts`` perturbed starts. The score is
``success rate − mean RMS x error [m] − 2 × fall rate`` in both (higher is better): a success with 0.2 m
RMS scores 0.8, standing still while the reference leaves about −1.1, a fall −2 or less (its RMS stops at
the fall, so without the charge falling at once would beat standing).

What lasts is data, not Ray's state: ``DIR/trials.csv`` has one row per trial (its settings, every
intermediate score, its judgement, status), rewritten after every result. A rerun reads it back: the
finished trials are told to TPE (``add_evaluated_point``) and to ASHA (their rung scores), the
unfinished ones are enqueued first and continue their run folders with ``--resume``, and only the
remaining trials are sampled. So a tune resumes after any stop (kill -9 included), and on a new machine
from a committed table (``--history``), where the unfinished trials start again. Ray's own files go to a
temporary folder that is removed.
"""

from __future__ import annotations

import csv
import ctypes
import datetime as _dt
import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import yaml

from ..records.folder_lock import FolderBusyError, lock_folder
from ..statistics.episodes import EvalPlan, evaluate_policy
from ..statistics.tables import EPISODE_FIELDS, write_table
from ..training.runstate import write_json_atomic
from .space import TuneError, point_hash, trial_config
from .study import display_path, init_ray, log_tail
from .trials import ENDED, TrialTable, read_trials, write_trials
from .tune_report import write_report
from .tune_spec import JudgeSpec, Tune, Variant

#: What a trial reports to Ray Tune: its score (higher is better) at its env steps.
METRIC, TIME_ATTR = "score", "env_steps"


# --------------------------------------------------------------------------- one trial (a Ray task)

def score_of(success: float, rms: float, fell: float) -> float:
    """The tune's objective: success rate − mean RMS x error [m] − 2 × fall rate (higher is better)."""
    return float(success) - float(rms) - 2.0 * float(fell)


def _die_with_parent() -> None:  # pragma: no cover - runs in the child between fork and exec
    """The trial's training process gets SIGTERM when its Ray worker dies (a pruned or cancelled trial):
    it then checkpoints and exits, instead of training on as an orphan."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass


def judge(run_dir: Path, starts: int, seed_base: int) -> dict[str, Any]:
    """The final judgement of a trial: its exported model from ``starts`` perturbed starts in PyBullet
    on the paper trajectory (cached in ``judgement.csv``)."""
    from ..controllers import load_policy   # the controllers load the MPC's solvers (seconds): only a judge needs them

    cache = run_dir / "judgement.csv"
    if cache.is_file():
        with open(cache, newline="") as f:
            rows = list(csv.DictReader(f))
        if len(rows) == starts:
            return {k: sum(float(r[k]) for r in rows) / len(rows) for k in ("success", "rms_x_error", "fell")}
    which = "best_success" if (run_dir / "best_success" / "policy.json").is_file() else "final_model"
    plan = EvalPlan(protocol="tune", config="tune", n_starts=starts, seed_base=seed_base)
    rows = evaluate_policy(lambda traj: load_policy(run_dir / which, trajectory=traj), plan, run_dir.parent.name, 0)
    write_table(rows, cache, EPISODE_FIELDS)
    return {k: sum(float(r[k]) for r in rows) / len(rows) for k in ("success", "rms_x_error", "fell")}


def _evaluations(path: Path) -> list[dict[str, str]]:
    try:
        with open(path, newline="") as f:
            return [r for r in csv.DictReader(f) if r.get("timesteps")]
    except FileNotFoundError:
        return []


def run_trial(point: dict[str, Any], variant: Variant, seed: int, judge_spec: JudgeSpec) -> None:
    """A Ray Tune trainable: train one sampled point as an ordinary run, report its training evaluations,
    then its judgement. Its run folder is ``<variant folder>/<settings hash>``; ``--resume`` when started."""
    from ray import tune   # ray: heavy and optional, only a run on Ray needs it

    run_dir = variant.folder / point_hash(point)
    run_dir.mkdir(parents=True, exist_ok=True)
    lock = open(run_dir / ".tune.lock", "w")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        raise TuneError(f"{run_dir} is being trained by another trial (the same settings twice at once)") from None
    config = trial_config(variant.base, variant.dims, point)
    merged = run_dir / f"{variant.name}.yaml"
    merged.write_text(yaml.safe_dump(config, sort_keys=False))
    meta = {}
    try:
        meta = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError):
        pass
    cmd = [sys.executable, "-m", "ewip_bullet.cli", "train", str(merged), "--seed", str(seed), "--out",
           str(run_dir), "--no-progress-bar"] + (["--resume"] if meta else [])
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    t0, reported = time.monotonic(), 0

    def report_new() -> None:
        nonlocal reported
        rows = _evaluations(run_dir / "evaluations.csv")
        for row in rows[reported:]:
            steps = int(float(row["timesteps"]))
            if steps >= variant.budget:   # the budget's result is the judgement, below
                continue
            tune.report({METRIC: score_of(float(row["success"]), float(row["tracking_rms_x"]), float(row["fell"])),
                         TIME_ATTR: steps,
                         "success": float(row["success"]), "rms_x_error": float(row["tracking_rms_x"]),
                         "judged": 0, "run_dir": str(run_dir), "minutes": (time.monotonic() - t0) / 60})
        reported = len(rows)

    if meta.get("status") not in ("finished", "stopped"):
        with open(run_dir / "tune.log", "a") as log:
            log.write(f"\n=== {_now()} {' '.join(cmd)}\n")
            log.flush()
            proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, cwd=run_dir,
                                    preexec_fn=_die_with_parent)
            try:
                while proc.poll() is None:
                    time.sleep(2.0)
                    report_new()
            finally:
                if proc.poll() is None:   # stopped by the scheduler: let the trainer checkpoint
                    proc.terminate()
                    try:
                        proc.wait(timeout=60)
                    except subprocess.TimeoutExpired:
                        proc.kill()
        if proc.returncode != 0:
            raise RuntimeError(f"training failed (exit {proc.returncode}); {run_dir / 'tune.log'}:\n"
                               + log_tail(run_dir / "tune.log"))
    report_new()
    res = judge(run_dir, judge_spec.starts, judge_spec.seed_base)
    tune.report({METRIC: score_of(res["success"], res["rms_x_error"], res["fell"]), TIME_ATTR: variant.budget,
                 "success": res["success"], "rms_x_error": res["rms_x_error"], "judged": 1, "run_dir": str(run_dir),
                 "minutes": (time.monotonic() - t0) / 60})


# --------------------------------------------------------------------------- the driver

def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _tracker(table: TrialTable, variant: Variant, by_point: dict[str, int]):
    """A Ray Tune callback (in the driver) that writes every trial's progress into the table."""
    from ray.tune import Callback   # ray: heavy and optional, only a run on Ray needs it

    class Tracker(Callback):
        def _row(self, trial) -> dict[str, Any]:
            point = {d.key: trial.config[d.key] for d in variant.dims}
            h = point_hash(point)
            if h not in by_point:
                by_point[h] = max([r["trial"] for r in table.of(variant.name)] + [-1]) + 1
            old = next((r for r in table.of(variant.name) if r["trial"] == by_point[h]), None)
            return old or {"variant": variant.name, "trial": by_point[h], "status": "running",
                           "run_dir": display_path(variant.folder / h), "env_steps": 0, "score": None,
                           "success": None, "rms_x_error": None, "judged": False, "minutes": None,
                           "settings": point, "results": []}

        def on_trial_start(self, iteration, trials, trial, **info):
            row = self._row(trial)
            row.update(status="running", results=[] if row["status"] != "running" else row["results"])
            table.upsert(row)

        def on_trial_result(self, iteration, trials, trial, result, **info):
            row = self._row(trial)
            row.update(status="running", env_steps=int(result[TIME_ATTR]), score=float(result[METRIC]),
                       success=float(result["success"]), rms_x_error=float(result["rms_x_error"]),
                       judged=bool(result["judged"]), minutes=float(result["minutes"]))
            if not result["judged"]:
                row["results"] = [r for r in row["results"] if r[0] < int(result[TIME_ATTR])] + \
                                 [(int(result[TIME_ATTR]), round(float(result[METRIC]), 6))]
            table.upsert(row)
            print(f"[tune] {variant.name} trial {row['trial']}: {'judged' if row['judged'] else 'steps'} "
                  f"{row['env_steps']:,} score {row['score']:+.3f} (success {row['success']:.2f}, "
                  f"RMS {row['rms_x_error']:.3f} m)", flush=True)

        def on_trial_complete(self, iteration, trials, trial, **info):
            row = self._row(trial)
            row["status"] = "complete" if row["judged"] else "pruned"
            table.upsert(row)
            print(f"[tune] {variant.name} trial {row['trial']}: {row['status']}", flush=True)

        def on_trial_error(self, iteration, trials, trial, **info):
            row = self._row(trial)
            row.update(status="error", score=None)
            table.upsert(row)
            print(f"[tune] {variant.name} trial {row['trial']}: error ({row['run_dir']}/tune.log)", file=sys.stderr,
                  flush=True)

    return Tracker()


def asha_scheduler(tune: Tune, variant: Variant, history: list[dict[str, Any]]):
    """ASHA over env steps (rungs at grace·η^k of the budget), told the rung scores of ended trials."""
    from ray.tune.schedulers import ASHAScheduler   # ray: heavy and optional, only a run on Ray needs it

    s = tune.spec
    asha = ASHAScheduler(time_attr=TIME_ATTR, metric=METRIC, mode="max", max_t=variant.budget,
                         grace_period=max(1, int(round(variant.budget * s.grace_fraction))),
                         reduction_factor=s.reduction_factor)
    for row in history:
        ghost = SimpleNamespace(trial_id=f"history_{row['trial']}")
        asha.on_trial_add(None, ghost)
        for steps, score in row["results"]:
            asha.on_trial_result(None, ghost, {TIME_ATTR: steps, METRIC: score})
        asha.on_trial_remove(None, ghost)
    return asha


def tpe_searcher(tune: Tune, variant: Variant, ended: list[dict[str, Any]], unfinished: list[dict[str, Any]]):
    """TPE (seeded) over the variant's space, told every ended trial, with the unfinished ones enqueued."""
    import optuna   # optuna: loaded only where it is used
    from ray.tune.search.optuna import OptunaSearch   # ray: heavy and optional, only a run on Ray needs it

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    space = {d.key: d.distribution() for d in variant.dims}
    searcher = OptunaSearch(space=space, metric=METRIC, mode="max",
                            sampler=optuna.samplers.TPESampler(seed=tune.spec.sampler_seed),
                            points_to_evaluate=[dict(r["settings"]) for r in unfinished] or None)
    for r in ended:
        inter = [score for _, score in r["results"]] or None
        if r["status"] == "error":
            searcher.add_evaluated_point(dict(r["settings"]), 0.0, error=True)
        else:
            searcher.add_evaluated_point(dict(r["settings"]), float(r["score"]), pruned=r["status"] == "pruned",
                                         intermediate_values=inter)
    return searcher


def run_tune(tune: Tune, only: list[str] | None = None, address: str | None = None,
             max_concurrent: int = 1, history: Path | None = None) -> int:
    """Run (or resume) the tune's variants in order; returns 1 if a variant has an errored trial."""
    from ray import tune as rt   # ray: heavy and optional, only a run on Ray needs it

    tune.out.mkdir(parents=True, exist_ok=True)
    lock = _lock_folder(tune.out)
    table_path = tune.out / "trials.csv"
    rows = read_trials(table_path)
    if history is not None and not rows:
        rows = read_trials(Path(history))
        for r in rows:   # a committed table: its unfinished trials start again here
            if r["status"] == "running":
                r["results"], r["env_steps"] = [], 0
        print(f"[tune] {len(rows)} trials from {history}", flush=True)
    table = TrialTable(table_path, rows)
    if rows:
        write_trials(table_path, rows)
    _record(tune, address, max_concurrent, only)
    failed = False
    for variant in tune.variants:
        if only and variant.name not in only:
            continue
        mine = table.of(variant.name)
        ended = [r for r in mine if r["status"] in ENDED]
        unfinished = [r for r in mine if r["status"] == "running"]
        todo = tune.spec.trials - len(ended)
        print(f"[tune] {variant.name}: {len(ended)} of {tune.spec.trials} trials ended"
              + (f", {len(unfinished)} to continue" if unfinished else "") + (f", {todo} to run" if todo > 0 else ""),
              flush=True)
        if todo <= 0:
            continue
        variant.folder.mkdir(parents=True, exist_ok=True)
        # Ray Tune's own files (under --out, which a cluster's nodes share) and a local Ray's session:
        # both removed after; what lasts is trials.csv.
        storage = tempfile.mkdtemp(prefix=".ray-", dir=tune.out)
        temp = None if address else tempfile.mkdtemp(prefix="ewip-tune-")
        try:
            init_ray(address, max_concurrent, temp, tune.spec.num_cpus)
            by_point = {point_hash(r["settings"]): r["trial"] for r in mine}
            trainable = rt.with_resources(
                rt.with_parameters(run_trial, variant=variant, seed=tune.spec.train_seed, judge_spec=tune.spec.judge),
                {"cpu": tune.spec.num_cpus})
            tuner = rt.Tuner(
                trainable,
                tune_config=rt.TuneConfig(search_alg=tpe_searcher(tune, variant, ended, unfinished[:todo]),
                                          scheduler=asha_scheduler(tune, variant, ended), num_samples=todo,
                                          max_concurrent_trials=max_concurrent),
                run_config=rt.RunConfig(name=variant.name, storage_path=storage, verbose=0,
                                        callbacks=[_tracker(table, variant, by_point)],
                                        failure_config=rt.FailureConfig(max_failures=0)))
            tuner.fit()
        finally:
            import ray   # heavy and optional: only a tune that runs needs it

            ray.shutdown()
            shutil.rmtree(storage, ignore_errors=True)
            if temp:
                shutil.rmtree(temp, ignore_errors=True)
        failed |= any(r["status"] == "error" for r in table.of(variant.name))
    page = write_report(tune)[2]
    print(f"[tune] results: {page}", flush=True)
    lock.release()
    return 1 if failed else 0


def _lock_folder(folder: Path):
    """One ``ewip tune`` per folder: an OS lock on ``folder/.lock``, naming the holder when taken."""
    try:
        return lock_folder(folder, "ewip tune")
    except FolderBusyError as err:
        raise TuneError(str(err)) from None


def _record(tune: Tune, address: str | None, max_concurrent: int, only: list[str] | None) -> None:
    path = tune.out / "tune.json"
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = {}
    runs = old.get("invocations", []) + [{"started": _now(), "address": address, "max_concurrent": max_concurrent,
                                          "only": only, "python": sys.executable}]
    write_json_atomic(path, {"name": tune.name, "tune_file": display_path(tune.path), "tune": tune.raw,
                             "sampler": "optuna TPESampler", "sampler_seed": tune.spec.sampler_seed,
                             "scheduler": "ASHA", "metric": f"{METRIC} = success rate - mean RMS x error [m] - 2 x fall rate",
                             "variants": {v.name: {"config": display_path(v.config_path),
                                                   "space": display_path(v.space_path), "budget": v.budget}
                                          for v in tune.variants},
                             "invocations": runs})
