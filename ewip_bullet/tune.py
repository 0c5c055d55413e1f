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

A search space (``train/spaces/<algo>.yaml``) maps a setting's key path under the algorithm (dotted for
nested keys: ``policy_kwargs.net_arch``, ``env_kwargs.saturate_cost``) to one of::

    {log_uniform: [lo, hi]}  {uniform: [lo, hi]}  {int: [lo, hi]}
    {choice: [a, b, ...]}    {choice: {label: value, ...}}   # labels for values that are not scalars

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
import hashlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from .checks import load_yaml_file, number, parse_dataclass
from .study import StudyError, _display_path, deep_merge, init_ray, log_tail
from .training.runstate import write_json_atomic

TRIAL_FIELDS = ("variant", "trial", "status", "run_dir", "env_steps", "score", "success", "rms_x_error",
                "judged", "minutes", "settings", "results")
SUMMARY_FIELDS = ("variant", "algorithm", "budget", "trials", "complete", "pruned", "error", "running",
                  "env_steps", "step_allowance", "minutes", "best_trial", "best_score", "best_success",
                  "best_rms_x_error", "saturate_cost", "best_settings")
#: The statuses of a trial that needs no more work.
ENDED = ("complete", "pruned", "error")
METRIC, TIME_ATTR = "score", "env_steps"


class TuneError(StudyError):
    """A tune file or search space is malformed, or a tune folder does not match its tune."""


# --------------------------------------------------------------------------- the search space

@dataclass(frozen=True)
class Dimension:
    """One searched setting: ``kind`` is log_uniform, uniform, int or choice; ``values`` maps a choice's
    labels to the values written into the config (for scalars, each label is its value's text)."""

    key: str
    kind: str
    low: float = 0.0
    high: float = 0.0
    values: tuple = ()        # (label, value) pairs of a choice

    def distribution(self):
        import optuna

        if self.kind == "choice":
            return optuna.distributions.CategoricalDistribution([label for label, _ in self.values])
        if self.kind == "int":
            return optuna.distributions.IntDistribution(int(self.low), int(self.high))
        return optuna.distributions.FloatDistribution(self.low, self.high, log=self.kind == "log_uniform")

    def value(self, sampled: Any) -> Any:
        """The config value of a sampled point (a choice's label becomes its value)."""
        if self.kind == "choice":
            for label, value in self.values:
                if label == sampled:
                    return value
            raise TuneError(f"{self.key}: {sampled!r} is not one of the choices {[l for l, _ in self.values]}")
        return int(sampled) if self.kind == "int" else float(sampled)


_KINDS = ("log_uniform", "uniform", "int", "choice")


def parse_space(data: Any, where: str) -> tuple[str, tuple[Dimension, ...]]:
    """A search space file's contents, ``{algo: {key.path: {kind: args}}}``, checked."""
    if not isinstance(data, dict) or len(data) != 1:
        raise TuneError(f"{where}: a search space has one top-level key, the algorithm, got "
                        f"{list(data) if isinstance(data, dict) else data!r}")
    (algo, body), = data.items()
    if not isinstance(body, dict) or not body:
        raise TuneError(f"{where}: {algo}: expected a mapping of setting -> distribution, got {body!r}")
    dims = []
    for key, spec in body.items():
        at = f"{where}: {algo}.{key}"
        if not isinstance(key, str) or not key or any(not part for part in key.split(".")):
            raise TuneError(f"{where}: {algo}: {key!r} is not a key path (names joined by '.')")
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in _KINDS:
            raise TuneError(f"{at}: give one of {{{', '.join(k + ': ...' for k in _KINDS)}}}, got {spec!r}")
        (kind, args), = spec.items()
        if kind == "choice":
            if isinstance(args, dict) and args and all(isinstance(k, str) and k for k in args):
                values = tuple(args.items())
            elif isinstance(args, list) and args and all(
                    v is None or isinstance(v, (bool, int, float, str)) for v in args):
                values = tuple((json.dumps(v) if not isinstance(v, str) else v, v) for v in args)
            else:
                raise TuneError(f"{at}: choice takes a non-empty list of scalars or a mapping label -> value, "
                                f"got {args!r}")
            if len({label for label, _ in values}) != len(values):
                raise TuneError(f"{at}: choice has duplicates: {args!r}")
            dims.append(Dimension(key, kind, values=values))
            continue
        if not isinstance(args, list) or len(args) != 2:
            raise TuneError(f"{at}: {kind} takes [low, high], got {args!r}")
        try:
            low, high = (number(v, f"{at}.{kind}", integer=kind == "int", lo=0 if kind == "log_uniform" else None,
                                lo_open=kind == "log_uniform") for v in args)
        except ValueError as err:
            raise TuneError(str(err)) from None
        if not low < high:
            raise TuneError(f"{at}: {kind} needs low < high, got {args!r}")
        dims.append(Dimension(key, kind, float(low), float(high)))
    return algo, tuple(dims)


def set_path(body: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted key path in a nested mapping (creating the mappings on the way)."""
    *parents, last = key.split(".")
    for name in parents:
        nxt = body.setdefault(name, {})
        if not isinstance(nxt, dict):
            raise TuneError(f"{key}: {name} is {nxt!r} in the config, not a mapping")
        body = nxt
    body[last] = value


def trial_config(base: dict[str, Any], dims: tuple[Dimension, ...], point: dict[str, Any]) -> dict[str, Any]:
    """The training config of one sampled point: ``base`` with each searched setting set."""
    (algo, body), = base.items()
    body = json.loads(json.dumps(body))  # a deep copy of plain data
    for dim in dims:
        set_path(body, dim.key, dim.value(point[dim.key]))
    return {algo: body}


def point_hash(point: dict[str, Any]) -> str:
    """A trial's folder name: the hash of its sampled settings (so a relaunched trial finds its run)."""
    return hashlib.sha1(json.dumps(point, sort_keys=True).encode()).hexdigest()[:10]


# --------------------------------------------------------------------------- the tune file

@dataclass(frozen=True)
class JudgeSpec:
    starts: int = field(default=8, metadata={"lo": 1, "hi": 1000})
    seed_base: int = field(default=20_000, metadata={"lo": 0})


@dataclass(frozen=True)
class TuneVariantSpec:
    config: str = field(metadata={"non_empty": True})
    space: str = field(metadata={"non_empty": True})
    overrides: dict = field(default_factory=dict)


@dataclass(frozen=True)
class TuneSpec:
    variants: dict[str, TuneVariantSpec]
    trials: int = field(metadata={"lo": 1, "hi": 10_000})
    name: str | None = None
    description: str | None = None
    sampler_seed: int = field(default=0, metadata={"lo": 0})
    train_seed: int = field(default=1000, metadata={"lo": 0})
    reduction_factor: float = field(default=3.0, metadata={"lo": 1, "lo_open": True, "hi": 100})
    grace_fraction: float = field(default=1 / 9, metadata={"lo": 0, "lo_open": True, "hi": 1})
    num_cpus: float = field(default=1.0, metadata={"lo": 0, "lo_open": True})
    judge: JudgeSpec = field(default_factory=JudgeSpec)


@dataclass
class Variant:
    """One variant of a tune: its base config (with the overrides), its space and its budget."""

    name: str
    algo: str
    base: dict[str, Any]
    config_path: Path
    space_path: Path
    dims: tuple[Dimension, ...]
    budget: int
    folder: Path


@dataclass
class Tune:
    name: str
    path: Path
    spec: TuneSpec
    raw: dict[str, Any]
    out: Path
    variants: list[Variant]


_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$")


def load_tune(path: str | Path, out: str | Path) -> Tune:
    """Read and check a tune file and its spaces; check a sample of each space's settings as configs."""
    from .training.config import ConfigError, parse_config

    path = Path(path)
    try:
        raw = load_yaml_file(path, "tune file")
        spec = parse_dataclass(TuneSpec, raw, str(path), top=True)
    except (FileNotFoundError, ValueError) as err:
        raise TuneError(str(err)) from None
    if not spec.variants:
        raise TuneError(f"{path}: variants must name at least one variant")
    out = Path(out).resolve()
    variants = []
    for name, var in spec.variants.items():
        where = f"{path}: variants.{name}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise TuneError(f"{path}: variant name {name!r} must be 1-64 letters, digits, '_' or '-', "
                            "starting with a letter or digit")
        config_path, space_path = (path.parent / var.config).resolve(), (path.parent / var.space).resolve()
        try:
            base = load_yaml_file(config_path, f"{where}: config")
            space = load_yaml_file(space_path, f"{where}: space")
        except (FileNotFoundError, ValueError) as err:
            raise TuneError(str(err)) from None
        if not isinstance(base, dict) or len(base) != 1:
            raise TuneError(f"{where}: config {config_path} must have one top-level key, the algorithm")
        algo = next(iter(base))
        base = deep_merge(base, var.overrides)
        space_algo, dims = parse_space(space, str(space_path))
        if space_algo != algo:
            raise TuneError(f"{where}: the space {space_path} is for {space_algo}, the config for {algo}")
        try:
            cfg = parse_config(base, source=f"{where} ({_display_path(config_path)})")
        except ConfigError as err:
            raise TuneError(str(err)) from None
        if cfg.learner != "jax":
            raise TuneError(f"{where}: ewip tune runs the jitted learner (learner: jax), got {cfg.learner}")
        variant = Variant(name, algo, base, config_path, space_path, dims, cfg.n_timesteps, out / name)
        check_space(variant, where)
        variants.append(variant)
    return Tune(spec.name or path.stem, path, spec, raw, out, variants)


def check_config(config: dict[str, Any], where: str) -> None:
    """A sampled config checked as strictly as a committed one (and PPO's rollout against its batch)."""
    from .training.config import ConfigError, parse_config

    try:
        cfg = parse_config(config, source=where)
    except ConfigError as err:
        raise TuneError(str(err)) from None
    hp = cfg.hyperparams
    if cfg.algo == "ppo":
        rollout = int(hp.get("n_steps", 2048)) * cfg.n_envs
        if rollout % int(hp.get("batch_size", 64)):
            raise TuneError(f"{where}: n_steps x n_envs = {rollout} is not a multiple of batch_size "
                            f"{hp.get('batch_size')}")


def check_space(variant: Variant, where: str, samples: int = 64) -> None:
    """64 seeded random points of a space must each give a valid config, so that a space which can sample a
    setting the learner refuses is refused before any trial runs."""
    import random

    rng = random.Random(0)
    for _ in range(samples):
        point = {}
        for d in variant.dims:
            if d.kind == "choice":
                point[d.key] = rng.choice(d.values)[0]
            elif d.kind == "int":
                point[d.key] = rng.randint(int(d.low), int(d.high))
            elif d.kind == "uniform":
                point[d.key] = rng.uniform(d.low, d.high)
            else:
                point[d.key] = math.exp(rng.uniform(math.log(d.low), math.log(d.high)))
        try:
            check_config(trial_config(variant.base, variant.dims, point), f"{where} with {point}")
        except TuneError as err:
            raise TuneError(f"{where}: the space {variant.space_path} samples a config the learner refuses: {err}") \
                from None


# --------------------------------------------------------------------------- the trial table

def read_trials(path: Path) -> list[dict[str, Any]]:
    """The rows of a trials table (``DIR/trials.csv`` or a committed copy), typed."""
    if not path.is_file():
        return []
    with open(path, newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != TRIAL_FIELDS:
            raise TuneError(f"{path}: not a trials table (columns {reader.fieldnames}, expected {list(TRIAL_FIELDS)})")
        rows = []
        for line, row in enumerate(reader, start=2):
            try:
                row["trial"] = int(row["trial"])
                row["settings"] = json.loads(row["settings"])
                row["results"] = [tuple(r) for r in json.loads(row["results"] or "[]")]
                for k in ("env_steps",):
                    row[k] = int(row[k]) if row[k] else 0
                for k in ("score", "success", "rms_x_error", "minutes"):
                    row[k] = float(row[k]) if row[k] not in ("", None) else None
                row["judged"] = row["judged"] in ("1", "True", "true")
            except (ValueError, TypeError) as err:
                raise TuneError(f"{path}: line {line}: {err}") from None
            if row["status"] not in (*ENDED, "running"):
                raise TuneError(f"{path}: line {line}: status {row['status']!r} is not one of {(*ENDED, 'running')}")
            rows.append(row)
    return rows


def write_trials(path: Path, rows: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=TRIAL_FIELDS)
        w.writeheader()
        for r in sorted(rows, key=lambda r: (r["variant"], r["trial"])):
            w.writerow({**r, "settings": json.dumps(r["settings"], sort_keys=True),
                        "results": json.dumps([list(x) for x in r["results"]]),
                        "judged": int(bool(r["judged"])),
                        **{k: ("" if r[k] is None else (f"{r[k]:.6g}" if isinstance(r[k], float) else r[k]))
                           for k in ("score", "success", "rms_x_error", "minutes")}})
    os.replace(tmp, path)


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
    from .controllers import load_policy
    from .statistics.evaluate import EvalPlan, evaluate_policy
    from .statistics.tables import EPISODE_FIELDS, write_table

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
    from ray import tune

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


class _Table:
    """The trials table of a tune folder, kept in memory and rewritten after every change."""

    def __init__(self, path: Path, rows: list[dict[str, Any]]) -> None:
        self.path, self.rows = path, rows

    def of(self, variant: str) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["variant"] == variant]

    def upsert(self, row: dict[str, Any]) -> None:
        for i, r in enumerate(self.rows):
            if r["variant"] == row["variant"] and r["trial"] == row["trial"]:
                self.rows[i] = row
                break
        else:
            self.rows.append(row)
        write_trials(self.path, self.rows)


def _tracker(table: _Table, variant: Variant, by_point: dict[str, int]):
    """A Ray Tune callback (in the driver) that writes every trial's progress into the table."""
    from ray.tune import Callback

    class Tracker(Callback):
        def _row(self, trial) -> dict[str, Any]:
            point = {d.key: trial.config[d.key] for d in variant.dims}
            h = point_hash(point)
            if h not in by_point:
                by_point[h] = max([r["trial"] for r in table.of(variant.name)] + [-1]) + 1
            old = next((r for r in table.of(variant.name) if r["trial"] == by_point[h]), None)
            return old or {"variant": variant.name, "trial": by_point[h], "status": "running",
                           "run_dir": _display_path(variant.folder / h), "env_steps": 0, "score": None,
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


def _scheduler(tune: Tune, variant: Variant, history: list[dict[str, Any]]):
    """ASHA over env steps (rungs at grace·η^k of the budget), told the rung scores of ended trials."""
    from types import SimpleNamespace

    from ray.tune.schedulers import ASHAScheduler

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


def _searcher(tune: Tune, variant: Variant, ended: list[dict[str, Any]], unfinished: list[dict[str, Any]]):
    """TPE (seeded) over the variant's space, told every ended trial, with the unfinished ones enqueued."""
    import optuna
    from ray.tune.search.optuna import OptunaSearch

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
    from ray import tune as rt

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
    table = _Table(table_path, rows)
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
                tune_config=rt.TuneConfig(search_alg=_searcher(tune, variant, ended, unfinished[:todo]),
                                          scheduler=_scheduler(tune, variant, ended), num_samples=todo,
                                          max_concurrent_trials=max_concurrent),
                run_config=rt.RunConfig(name=variant.name, storage_path=storage, verbose=0,
                                        callbacks=[_tracker(table, variant, by_point)],
                                        failure_config=rt.FailureConfig(max_failures=0)))
            tuner.fit()
        finally:
            import ray
            import shutil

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
    from .folder_lock import FolderBusyError, lock_folder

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
    write_json_atomic(path, {"name": tune.name, "tune_file": _display_path(tune.path), "tune": tune.raw,
                             "sampler": "optuna TPESampler", "sampler_seed": tune.spec.sampler_seed,
                             "scheduler": "ASHA", "metric": f"{METRIC} = success rate - mean RMS x error [m] - 2 x fall rate",
                             "variants": {v.name: {"config": _display_path(v.config_path),
                                                   "space": _display_path(v.space_path), "budget": v.budget}
                                          for v in tune.variants},
                             "invocations": runs})


# --------------------------------------------------------------------------- results

def summary_rows(tune: Tune, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per variant: trials by status, the steps used against the allowance, the best judged trial."""
    out = []
    for v in tune.variants:
        mine = [r for r in rows if r["variant"] == v.name]
        judged = [r for r in mine if r["status"] == "complete" and r["score"] is not None]
        best = max(judged, key=lambda r: r["score"], default=None)
        count = {s: sum(r["status"] == s for r in mine) for s in (*ENDED, "running")}
        sat = None
        if best is not None:
            sat = trial_config(v.base, v.dims, best["settings"])[v.algo].get("env_kwargs", {}).get("saturate_cost", True)
        out.append({"variant": v.name, "algorithm": v.algo, "budget": v.budget, "trials": len(mine), **count,
                    "env_steps": sum(r["env_steps"] for r in mine), "step_allowance": tune.spec.trials * v.budget,
                    "minutes": round(sum(r["minutes"] or 0 for r in mine), 1),
                    "best_trial": "" if best is None else best["trial"],
                    "best_score": "" if best is None else round(best["score"], 4),
                    "best_success": "" if best is None else best["success"],
                    "best_rms_x_error": "" if best is None else round(best["rms_x_error"], 4),
                    "saturate_cost": "" if sat is None else sat,
                    "best_settings": "" if best is None else json.dumps(best["settings"], sort_keys=True)})
    return out


def best_config(variant: Variant, rows: list[dict[str, Any]]) -> tuple[dict[str, Any], dict] | None:
    judged = [r for r in rows if r["variant"] == variant.name and r["status"] == "complete"]
    if not judged:
        return None
    best = max(judged, key=lambda r: r["score"])
    return trial_config(variant.base, variant.dims, best["settings"]), best


def write_best(tune: Tune, folder: Path, force: bool = False) -> list[Path]:
    """Each variant's best judged trial as an ordinary training config ``folder/<variant>.yaml``."""
    rows = read_trials(tune.out / "trials.csv")
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for v in tune.variants:
        found = best_config(v, rows)
        if found is None:
            print(f"[tune] {v.name}: no judged trial yet; no config written", file=sys.stderr)
            continue
        config, best = found
        path = folder / f"{v.name}.yaml"
        if path.exists() and not force:
            raise TuneError(f"{path} exists; pass --force to replace it")
        header = (f"# The best of {sum(r['variant'] == v.name for r in rows)} trials of the tune {tune.name} "
                  f"({_display_path(tune.path)}), trial {best['trial']}:\n# score {best['score']:.4f} (success "
                  f"{best['success']:.2f}, mean RMS x error {best['rms_x_error']:.4f} m over {tune.spec.judge.starts} "
                  f"PyBullet starts).\n# A variant of {_display_path(v.config_path)}; searched: "
                  f"{', '.join(d.key for d in v.dims)}.\n")
        path.write_text(header + yaml.safe_dump(config, sort_keys=False))
        written.append(path)
    return written


def write_report(tune: Tune) -> tuple[Path, list[Path], Path]:
    """``DIR/summary.csv``, one figure per variant (``DIR/<variant>.png``): the best judged score against
    trials, and the settings' importances (Optuna's PED-ANOVA) over the trials that ended; and the page of
    both with the winning settings, ``DIR/index.html``."""
    from .pages import write_tune_page
    from .statistics.tables import write_table

    rows = read_trials(tune.out / "trials.csv")
    summary = tune.out / "summary.csv"
    table = summary_rows(tune, rows)
    write_table(table, summary, SUMMARY_FIELDS)
    figures = {}
    for v in tune.variants:
        mine = sorted((r for r in rows if r["variant"] == v.name), key=lambda r: r["trial"])
        if mine:
            figures[v.name] = tuning_figure(v, mine, tune.out / f"{v.name}.png")
    page = write_tune_page(tune.out, tune.name, table, figures,
                           metric="success rate − mean RMS x error [m] − 2 × fall rate (higher is better)")
    return summary, list(figures.values()), page


def importances(variant: Variant, rows: list[dict[str, Any]]) -> dict[str, float]:
    """PED-ANOVA importances (Optuna's own, no scikit-learn as its fANOVA needs) of the searched settings
    for the ended trials' scores (empty under 4 trials)."""
    import optuna

    ended = [r for r in rows if r["status"] in ("complete", "pruned") and r["score"] is not None]
    if len(ended) < 4:
        return {}
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="maximize")
    dists = {d.key: d.distribution() for d in variant.dims}
    for r in ended:
        study.add_trial(optuna.trial.create_trial(params=r["settings"], distributions=dists, value=r["score"]))
    try:
        return optuna.importance.get_param_importances(
            study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
    except (RuntimeError, ValueError):
        return {}


def tuning_figure(variant: Variant, rows: list[dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4))
    best, xs, ys = -math.inf, [], []
    for r in rows:
        if r["status"] == "complete" and r["score"] is not None:
            best = max(best, r["score"])
        if math.isfinite(best):
            xs.append(r["trial"])
            ys.append(best)
    pts = [(r["trial"], r["score"], r["status"]) for r in rows if r["score"] is not None]
    for status, colour in (("complete", "tab:blue"), ("pruned", "tab:gray"), ("running", "tab:orange")):
        sel = [(t, s) for t, s, st in pts if st == status]
        if sel:
            a.scatter(*zip(*sel), s=14, color=colour, label=status)
    if xs:
        a.step(xs, ys, where="post", color="k", label="best judged")
    a.set(xlabel="trial", ylabel="score = success − RMS [m] − 2·falls", title=f"{variant.name}: best result against trials")
    a.legend(fontsize=8)
    imp = importances(variant, rows)
    if imp:
        keys = list(imp)[::-1]
        b.barh(keys, [imp[k] for k in keys], color="tab:blue")
        b.set(xlabel="importance (PED-ANOVA)", title="settings' importances")
    else:
        b.text(0.5, 0.5, "importances need 4 ended trials", ha="center", va="center")
        b.set_axis_off()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def print_plan(tune: Tune) -> None:
    rows = read_trials(tune.out / "trials.csv")
    print(f"[tune] {tune.name}: {tune.spec.trials} trials per variant, TPE seed {tune.spec.sampler_seed}, "
          f"ASHA rungs from {tune.spec.grace_fraction:.3g} of the budget (reduction {tune.spec.reduction_factor:g})")
    for v in tune.variants:
        ended = sum(r["variant"] == v.name and r["status"] in ENDED for r in rows)
        print(f"  {v.name:10s} {v.algo:5s} budget {v.budget:,} steps  {len(v.dims)} settings searched "
              f"({', '.join(d.key for d in v.dims)})  {ended} ended  -> {_display_path(v.folder)}")
