"""``ewip study``: run a grid of training runs (variants x seeds) as Ray tasks.

    ewip study STUDY.yaml --out DIR [--address ADDR] [--max-concurrent N] [--dry-run]

A study file (checked strictly: an unknown key, a wrong type or a missing config
file is an error that names it)::

    name: smoke                      # optional (default: the file's stem)
    description: two tiny runs       # optional
    seeds: 3                         # a count (seeds 0..2) or a list of ints; the default for variants
    num_cpus: 1                      # optional: CPUs Ray reserves per run (default 1)
    overrides:                       # optional, per algorithm: merged over every config of that algorithm
      ppo: {n_timesteps: 2000}
    variants:                        # name -> variant (name: letters, digits, _ . -)
      ppo:
        config: ../configs/ppo.yaml  # relative to this study file
        overrides:                   # optional: a nested mapping merged over the config's YAML
          ppo: {eval_freq: 500}
        seeds: [0, 1]                # optional: this variant's seeds

Each run is ``DIR/<variant>/seed_<s>/``: the merged config is written there as
``<variant>.yaml`` and trained with ``python -m ewip_bullet.cli train <that file>
--seed S --out <run dir> [--resume]`` in a subprocess of a Ray task, so a run can be
repeated from its folder alone and the study does not depend on the trainer's internals.
A run whose ``run.json`` says finished (or stopped: stop_on_success) is skipped; any
other run folder with a ``run.json`` (killed, interrupted, failed) continues with
``--resume``. At the end ``DIR/summary.csv`` has one row per run and ``DIR/study.json``
records the study as run.
"""

from __future__ import annotations

import csv
import datetime as _dt
import json
import logging
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ..records.folder_lock import FolderBusyError, lock_folder
from ..schema import deep_merge, load_yaml_file, parse_dataclass
from ..training.config import ALGORITHMS as SB3_ALGORITHMS
from ..training.config import JAX_ALGORITHMS, ConfigError, parse_config
from ..training.runstate import write_json_atomic

#: run.json statuses of a run that needs no more training ("stopped": stop_on_success / time limit).
DONE_STATUSES = ("finished", "stopped")

#: The algorithms a study's ``overrides`` may name: those of either learner.
ALGORITHMS = tuple(dict.fromkeys(SB3_ALGORITHMS + JAX_ALGORITHMS))
#: A variant name: a run folder name, so a letter or digit first (never "." or ".."), at most 64 characters.
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
#: How long a Ray address is given to answer before the study gives up [s] (Ray itself retries for minutes).
ADDRESS_TIMEOUT_S = 10.0

SUMMARY_FIELDS = ("variant", "seed", "config", "overrides", "status", "action", "env_steps", "episodes",
                  "minutes", "success", "rms_x_error", "final_x_error", "return", "first_success_steps",
                  "best_success_rms_x_error", "mean_max_reward", "run_dir", "log", "rms_v_error")


class StudyError(ValueError):
    """A study file is malformed, or a run folder does not match its study."""


@dataclass
class Run:
    """One training run of a study: a variant's merged config and one seed."""

    variant: str
    seed: int
    config_path: Path                 # the variant's base config
    overrides: dict[str, Any]         # study-level + variant overrides, as merged
    merged: dict[str, Any]            # the config trained: base YAML with the overrides merged over it
    run_dir: Path
    action: str = "new"               # new | resume | skip

    @property
    def merged_path(self) -> Path:
        return self.run_dir / f"{self.variant}.yaml"

    @property
    def log_path(self) -> Path:
        return self.run_dir / "study.log"


@dataclass
class Study:
    name: str
    path: Path
    spec: dict[str, Any]
    runs: list[Run] = field(default_factory=list)
    num_cpus: float = 1.0


# --------------------------------------------------------------------------- loading and planning

@dataclass(frozen=True)
class VariantSpec:
    """One variant of a study file: a training config (relative to the study file), overrides merged
    over it, and its own seeds (else the study's)."""

    config: str = field(metadata={"non_empty": True})
    overrides: dict = field(default_factory=dict)
    seeds: int | list | None = None


@dataclass(frozen=True)
class StudySpec:
    """A study file, as :func:`ewip_bullet.schema.parse_dataclass` reads it (unknown keys refused)."""

    variants: dict[str, VariantSpec]
    name: str | None = None
    description: str | None = None
    seeds: int | list | None = None
    num_cpus: float = field(default=1.0, metadata={"lo": 0, "lo_open": True})
    overrides: dict = field(default_factory=dict)


def parse_seeds(value: Any, where: str) -> list[int]:
    """Seeds as a count ``n`` (0..n-1) or a list of distinct ints."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise StudyError(f"{where}: seeds must be a count >= 1 or a list of ints, got {value!r}")
        return list(range(value))
    if (isinstance(value, list) and value
            and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in value)):
        if len(set(value)) != len(value):
            raise StudyError(f"{where}: seeds has duplicates: {value!r}")
        return list(value)
    raise StudyError(f"{where}: seeds must be a count >= 1 or a non-empty list of ints >= 0, got {value!r}")


def _load_yaml(path: Path, what: str, extends: bool = False) -> Any:
    """The YAML of ``path`` (a training config's ``extends:`` resolved with ``extends``), errors as StudyError."""
    try:
        return load_yaml_file(path, what, extends=extends)
    except (FileNotFoundError, ValueError) as e:
        raise StudyError(str(e)) from None


def display_path(path: Path) -> str:
    """``path`` relative to the working directory where it lies below it, else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path.resolve())


def load_study(path: str | Path, out: str | Path) -> Study:
    """Read and check a study file and plan its runs under ``out`` (nothing is written)."""
    path = Path(path)
    spec = _load_yaml(path, "study file")
    if not isinstance(spec, dict):
        raise StudyError(f"{path}: a study is a mapping with 'variants' (and 'seeds'), got {spec!r}")
    try:
        parsed = parse_dataclass(StudySpec, spec, str(path), top=True)
    except ValueError as err:
        raise StudyError(str(err)) from None
    if not parsed.variants:
        raise StudyError(f"{path}: variants must name at least one variant (name -> {{config, overrides, seeds}})")
    study_overrides = parsed.overrides
    bad = [k for k in study_overrides if k not in ALGORITHMS]
    if bad:
        raise StudyError(f"{path}: overrides: keys are algorithms ({', '.join(ALGORITHMS)}), got {bad!r}")
    for algo, body in study_overrides.items():
        if not isinstance(body, dict):
            raise StudyError(f"{path}: overrides.{algo} must be a mapping of settings, got {body!r}")
    num_cpus = parsed.num_cpus
    default_seeds = parse_seeds(parsed.seeds, f"{path}: seeds") if parsed.seeds is not None else None

    out = Path(out).resolve()
    study = Study(name=parsed.name or path.stem, path=path, spec=spec, num_cpus=float(num_cpus))
    for name, var in parsed.variants.items():
        where = f"{path}: variants.{name}"
        if not isinstance(name, str) or not _NAME.match(name):
            raise StudyError(f"{path}: variant name {name!r} must be 1-64 letters, digits, '_', '.' or '-', "
                             "starting with a letter or digit (it names the run folders)")
        if name == "config":  # the trainer writes config.yaml into the run folder itself
            raise StudyError(f"{path}: variant name 'config' is reserved")
        config_path = (path.parent / var.config).resolve()
        base = _load_yaml(config_path, f"{where}: config file", extends=True)
        if not isinstance(base, dict) or len(base) != 1:
            raise StudyError(f"{where}: config {config_path} must have one top-level key, the algorithm")
        algo = next(iter(base))
        overrides = deep_merge({algo: study_overrides[algo]} if algo in study_overrides else {},
                               var.overrides)
        merged = deep_merge(base, overrides)
        try:
            parse_config(merged, source=f"{where} ({display_path(config_path)} + overrides)")
        except ConfigError as e:
            raise StudyError(str(e)) from None
        if var.seeds is not None:
            seeds = parse_seeds(var.seeds, f"{where}: seeds")
        elif default_seeds is not None:
            seeds = default_seeds
        else:
            raise StudyError(f"{where}: no seeds (give 'seeds' in the study or the variant)")
        for s in seeds:
            run = Run(name, s, config_path, overrides, merged, out / name / f"seed_{s}")
            run.action = plan_action(run)
            study.runs.append(run)
    return study


def select_runs(study: Study, only: list[str]) -> list[int]:
    """Indices of the runs that ``only`` names, in its order: ``VARIANT`` or ``VARIANT:SEEDS``, where SEEDS
    is a comma list of seeds and ranges (``ppo:0,3-5``). Lets a study be finished in another order, or on
    another machine, without editing its file."""
    index = {(r.variant, r.seed): i for i, r in enumerate(study.runs)}
    variants = {r.variant for r in study.runs}
    chosen: list[int] = []
    for item in only:
        name, _, seeds_text = item.partition(":")
        if name not in variants:
            raise StudyError(f"--only {item!r}: no variant {name!r} in {study.path} "
                             f"(its variants: {', '.join(sorted(variants))})")
        if seeds_text:
            seeds: list[int] = []
            for part in seeds_text.split(","):
                lo, dash, hi = part.partition("-")
                try:
                    seeds += list(range(int(lo), int(hi) + 1)) if dash else [int(lo)]
                except ValueError:
                    raise StudyError(f"--only {item!r}: seeds are a comma list of ints and ranges "
                                     f"like 0,3-5, got {seeds_text!r}") from None
                if dash and int(hi) < int(lo):
                    raise StudyError(f"--only {item!r}: the range {part!r} is empty (write it low-high)")
        else:
            seeds = [r.seed for r in study.runs if r.variant == name]
        for s in seeds:
            if (name, s) not in index:
                raise StudyError(f"--only {item!r}: {study.path} has no seed {s} for {name!r}")
            if index[name, s] not in chosen:
                chosen.append(index[name, s])
    return chosen


def read_json(path: Path) -> dict[str, Any]:
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return {}


def plan_action(run: Run) -> str:
    """``skip`` a finished run, ``resume`` any other started one, else ``new``.

    A started run must have been started from the same merged config: a study edited
    since would otherwise mix two configs in one folder."""
    meta = read_json(run.run_dir / "run.json")
    if not meta:
        return "new"
    if run.merged_path.exists():
        previous = _load_yaml(run.merged_path, "run config")
        if previous != run.merged:
            raise StudyError(f"{run.run_dir} was trained from a different config than the study now gives "
                             f"(compare {run.merged_path}); use another --out or remove that folder")
    return "skip" if meta.get("status") in DONE_STATUSES else "resume"


# --------------------------------------------------------------------------- one run (a Ray task)

def train_command(run: Run, python: str) -> list[str]:
    cmd = [python, "-m", "ewip_bullet.cli", "train", str(run.merged_path), "--seed", str(run.seed),
           "--out", str(run.run_dir), "--no-progress-bar"]
    return cmd + (["--resume"] if run.action == "resume" else [])


def execute_run(run: Run) -> dict[str, Any]:
    """Train one run in a subprocess (log in ``study.log``); returns its exit code and wall time."""
    run.run_dir.mkdir(parents=True, exist_ok=True)
    run.merged_path.write_text(yaml.safe_dump(run.merged, sort_keys=False))
    env = dict(os.environ)
    # torch threads come from the config (torch_threads, default 1); this caps BLAS/OpenMP too.
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    t0 = time.monotonic()
    with open(run.log_path, "a") as log:
        log.write(f"\n=== {_now()} {' '.join(train_command(run, sys.executable))}\n")
        log.flush()
        proc = subprocess.Popen(train_command(run, sys.executable), stdout=log, stderr=subprocess.STDOUT,
                                env=env, cwd=run.run_dir)
        try:
            rc = proc.wait()
        except BaseException:  # cancelled (Ctrl-C on the driver): let the trainer checkpoint
            proc.terminate()
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
            raise
    return {"returncode": rc, "wall_s": time.monotonic() - t0}


# --------------------------------------------------------------------------- results

def _float(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def last_evaluation(run_dir: Path) -> dict[str, str]:
    path = run_dir / "evaluations.csv"
    if not path.exists():
        return {}
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows[-1] if rows else {}


def summary_row(run: Run, result: dict[str, Any] | None) -> dict[str, Any]:
    """One summary.csv row from the run folder (summary.json, run.json, evaluations.csv)."""
    meta = read_json(run.run_dir / "run.json")
    summ = read_json(run.run_dir / "summary.json")
    last = last_evaluation(run.run_dir)
    status = meta.get("status") or "not started"
    if result is not None and result["returncode"] != 0:
        status = "failed"
    first, best = summ.get("first_success") or {}, summ.get("best_success") or {}
    minutes = summ.get("wall_clock_min")
    if minutes is None and result is not None:
        minutes = round(result["wall_s"] / 60, 2)
    return {
        "variant": run.variant, "seed": run.seed, "config": display_path(run.config_path),
        "overrides": json.dumps(run.overrides, sort_keys=True), "status": status, "action": run.action,
        "env_steps": summ.get("env_steps", meta.get("num_timesteps")), "episodes": summ.get("episodes"),
        "minutes": minutes,
        # The last evaluation on the paper trajectory: the policy the run ended with.
        "success": int(last["success"]) if last else None,
        "rms_x_error": _float(last.get("tracking_rms_x")), "final_x_error": _float(last.get("final_error_x")),
        "return": _float(last.get("return")),
        "first_success_steps": first.get("env_steps"), "best_success_rms_x_error": best.get("tracking_rms_x"),
        "mean_max_reward": _float(summ.get("mean_max_reward")),
        "run_dir": display_path(run.run_dir), "log": display_path(run.log_path) if run.log_path.exists() else "",
        # The two-wheeled velocity task's last evaluation: its RMS v error on the command suite.
        "rms_v_error": _float(last.get("rms_v")),
    }


def write_summary_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """The summary, through a temporary file and a rename (a crash leaves the old one whole). It is
    rebuilt from the run folders at each invocation, so every run the study holds is in it."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=SUMMARY_FIELDS)
        w.writeheader()
        w.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in rows)
    os.replace(tmp, path)


def log_tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except FileNotFoundError:
        return "(no log)"


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _fmt_min(seconds: float) -> str:
    return f"{seconds / 60:.1f} min"


# --------------------------------------------------------------------------- driver

def init_ray(address: str | None, max_concurrent: int | None, temp_dir: str, cpus_per_run: float = 1.0) -> str:
    """Start a local Ray (quiet, its files in ``temp_dir``) or connect to ``address``; returns the address.
    A local Ray gets the CPUs of ``max_concurrent`` runs of ``cpus_per_run`` each (else the machine's, and
    never fewer than one run needs: a run asking more CPUs than Ray has would wait forever)."""
    import ray   # heavy and optional: only a study that runs needs it

    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    quiet = {"include_dashboard": False, "logging_level": logging.WARNING, "log_to_driver": False}
    if address:
        if address != "auto":
            check_address(address)
        try:
            ray.init(address=address, **quiet)
        except ConnectionError as err:
            raise StudyError(f"--address {address}: no Ray cluster to connect to ({err})") from None
    else:
        need = math.ceil(cpus_per_run)
        cpus = math.ceil(max_concurrent * cpus_per_run) if max_concurrent else max(os.cpu_count() or 1, need)
        ray.init(num_cpus=max(cpus, need), _temp_dir=temp_dir, **quiet)
    return ray.get_runtime_context().gcs_address


def check_address(address: str, timeout: float = ADDRESS_TIMEOUT_S) -> None:
    """Refuse ``address`` (``host:port`` or ``ray://host:port``) unless something accepts a connection there
    within ``timeout`` seconds: Ray retries a dead address for minutes without a word."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit():
        raise StudyError(f"--address {address!r}: give 'auto' or host:port (e.g. 10.0.0.5:6379)")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as err:
        raise StudyError(f"--address {address}: no Ray cluster answers there within {timeout:g} s ({err})") from None


def run_study(study: Study, out: Path, address: str | None = None, max_concurrent: int | None = None,
              only: list[int] | None = None) -> int:
    """Run the study's pending runs on Ray (those of ``only``, in its order, when given: see
    ``select_runs``); write summary.csv and study.json; 1 if any run failed."""
    out.mkdir(parents=True, exist_ok=True)
    try:  # one study per folder: a second would resume the first's running runs and record them failed
        lock = lock_folder(out, f"ewip study {study.path.name}")
    except FolderBusyError as err:
        raise StudyError(str(err)) from None
    try:
        return _run_study(study, out, address, max_concurrent, only)
    finally:
        lock.release()


def _run_study(study: Study, out: Path, address: str | None, max_concurrent: int | None,
               only: list[int] | None) -> int:
    import ray   # ray: heavy and optional, only a run on Ray needs it

    started, t0 = _now(), time.monotonic()
    order = list(range(len(study.runs))) if only is None else only
    todo = [i for i in order if study.runs[i].action != "skip"]   # indices into study.runs
    skipped = sum(study.runs[i].action == "skip" for i in order)
    left_out = len(study.runs) - len(order)
    print(f"[study] {study.name}: {len(study.runs)} runs, {skipped} finished already, {len(todo)} to run"
          + (f", {left_out} not selected by --only" if left_out else ""), flush=True)
    results: dict[int, dict[str, Any]] = {}
    ray_address = ""
    if todo:
        temp_dir = None if address else tempfile.mkdtemp(prefix="ewip-ray-")   # a local Ray's files
        limit = max_concurrent or len(todo)
        pending = list(todo)
        in_flight: dict[Any, int] = {}
        try:
            ray_address = init_ray(address, max_concurrent, temp_dir, study.num_cpus)
            task = ray.remote(num_cpus=study.num_cpus, max_retries=0)(execute_run)
            while pending or in_flight:
                while pending and len(in_flight) < limit:  # keep at most ``limit`` runs in flight
                    i = pending.pop(0)
                    in_flight[task.remote(study.runs[i])] = i
                ready, _ = ray.wait(list(in_flight), num_returns=1)
                i = in_flight.pop(ready[0])
                try:
                    results[i] = ray.get(ready[0])
                except Exception as e:  # the task itself broke (not the trainer): report, keep going
                    results[i] = {"returncode": -1, "wall_s": 0.0, "error": repr(e)}
                _report_progress(study.runs[i], results[i], len(results), len(todo), time.monotonic() - t0)
        except KeyboardInterrupt:
            print("[study] interrupted: stopping the runs (they checkpoint; rerun the study to resume)",
                  file=sys.stderr, flush=True)
            for ref in in_flight:
                ray.cancel(ref)
            raise
        finally:
            ray.shutdown()
            if temp_dir:
                shutil.rmtree(temp_dir, ignore_errors=True)  # Ray's session logs; the runs log to study.log

    rows = [summary_row(r, results.get(i)) for i, r in enumerate(study.runs)]
    write_summary_csv(out / "summary.csv", rows)
    failed = [rows[i] for i in order if rows[i]["status"] not in DONE_STATUSES]
    record = {"name": study.name, "study_file": display_path(study.path), "study": study.spec,
              "out": str(out), "ray_address": ray_address or None, "requested_address": address,
              "max_concurrent": max_concurrent, "only": None if only is None else
              [f"{study.runs[i].variant}:{study.runs[i].seed}" for i in only], "started": started, "ended": _now(),
              "wall_s": round(time.monotonic() - t0, 1), "n_runs": len(rows), "n_skipped": skipped,
              "n_failed": len(failed), "python": sys.executable,
              "runs": [{k: row[k] for k in ("variant", "seed", "config", "action", "status", "run_dir")}
                       for row in rows]}
    # Each invocation's record is kept: the earlier ones under "earlier" (newest last).
    previous = read_json(out / "study.json")
    if not previous and (out / "study.json").exists() and (out / "study.json").stat().st_size:
        # Unreadable: keep it beside the new record rather than drop the history it held.
        kept = out / f"study.json.unreadable-{int(time.time())}"
        (out / "study.json").rename(kept)
        print(f"[study] {out / 'study.json'} was not readable JSON; kept as {kept.name}", file=sys.stderr)
    earlier = previous.pop("earlier", []) + ([previous] if previous else [])
    if earlier:
        record["earlier"] = [{k: e.get(k) for k in ("started", "ended", "wall_s", "n_runs", "n_skipped",
                                                    "n_failed", "max_concurrent", "only")} for e in earlier]
    write_json_atomic(out / "study.json", record)
    complete = sum(rows[i]["status"] in DONE_STATUSES for i in order)
    everything = sum(row["status"] in DONE_STATUSES for row in rows)
    print(f"[study] done in {_fmt_min(time.monotonic() - t0)}: {complete}/{len(order)} "
          f"{'selected ' if only is not None else ''}runs complete"
          + (f" ({everything}/{len(rows)} of the whole study)" if only is not None else "")
          + f"; {out / 'summary.csv'}", flush=True)
    for row in failed:
        print(f"[study] {row['variant']}/seed_{row['seed']}: {row['status']} (log: {row['log']})", file=sys.stderr)
    return 1 if failed else 0


def _report_progress(run: Run, result: dict[str, Any], done: int, total: int, elapsed: float) -> None:
    eta = elapsed / done * (total - done)
    what = "ok" if result["returncode"] == 0 else f"FAILED (exit {result['returncode']}; log {run.log_path})"
    print(f"[study] {done}/{total} {run.variant}/seed_{run.seed} {what} in {_fmt_min(result['wall_s'])}; "
          f"elapsed {_fmt_min(elapsed)}, ETA {_fmt_min(eta)}", flush=True)
    if result["returncode"] != 0:
        print(result.get("error") or log_tail(run.log_path), file=sys.stderr, flush=True)


def print_plan(study: Study, only: list[int] | None = None) -> None:
    order = range(len(study.runs)) if only is None else only
    print(f"[study] {study.name}: {len(study.runs)} runs ({study.num_cpus:g} CPU each)"
          + (f"; --only selects {len(order)}, in this order" if only is not None else ""))
    for r in (study.runs[i] for i in order):
        print(f"  {r.action:6s} {r.variant}/seed_{r.seed}  {display_path(r.config_path)}"
              f"  overrides={json.dumps(r.overrides, sort_keys=True)}  -> {display_path(r.run_dir)}")
