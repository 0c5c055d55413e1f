"""Learning curves over seeds: the training evaluation (``evaluations.csv``: the deterministic policy on the
paper trajectory, in PyBullet, every ``eval_freq`` env steps) aggregated per env step with the IQM (the mean for
the success rate) and its 95 % stratified-bootstrap CI over seeds, as :func:`~.aggregate.interval_estimate`
gives it, and drawn as one panel per metric and pair of variants.

Two steps, as for the episode tables, so that the curves can be redrawn from a small committed file:

1. :func:`collect_evaluations` reads every finished run of an ``ewip study`` folder into one row per run ×
   evaluation (:data:`CURVE_FIELDS`); this needs the run folders.
2. :func:`learning_curves` aggregates those rows per variant, env step and metric; :func:`curve_summary`
   sums each seed's curve up (its last evaluation and its mean over every evaluation: the area under the
   curve over its length) and compares the variants of a pair with :func:`~.aggregate.probability_of_improvement`;
   :func:`plot_learning_curves` draws the curves.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..records.csvtable import read_table
from ..media.plotting import pyplot, save_figure
from ..experiments.study import DONE_STATUSES
from .aggregate import interval_estimate, probability_of_improvement

#: The columns of a collected evaluation table (one row per run × training evaluation) of the planar robot's
#: runs; a velocity-task study's has its task's columns (``rms_v``, ``rms_omega``, ``rms_h``) in place of the
#: x errors (:data:`ewip_bullet.training.runlog.VELOCITY_TASK`).
CURVE_FIELDS = ("variant", "seed", "timesteps", "episodes", "wall_s", "return", "tracking_rms_x", "final_error_x",
                "success", "fell")
#: The columns every evaluation table has, whatever its task.
COMMON_FIELDS = ("variant", "seed", "timesteps", "episodes", "wall_s", "return", "success", "fell")
#: Columns that are not metrics.
_NOT_METRICS = ("variant", "seed", "timesteps", "episodes", "wall_s")
#: The metrics of a curve by default: evaluation columns. Higher is better for ``return`` and ``success``.
CURVE_METRICS = ("return", "tracking_rms_x", "success")
CURVE_HIGHER_IS_BETTER = {"return", "success"}
#: A 0/1 outcome is aggregated as a mean (its IQM would be 0 or 1); the other metrics as the IQM.
CURVE_AGGREGATE = {"success": "mean", "fell": "mean"}
#: The columns of :func:`learning_curves`' table.
CURVE_STAT_FIELDS = ("variant", "metric", "timesteps", "n_seeds", "window", "iqm", "ci_low", "ci_high")
#: The columns of :func:`curve_summary`'s table: per variant and metric, the seeds' last evaluation and curve mean
#: (IQM [CI]), and against its pair's base variant P(variant better) [CI] and the evaluation steps at which the
#: two CIs do not overlap.
SUMMARY_FIELDS = ("variant", "base", "metric", "statistic", "n_seeds", "iqm", "ci_low", "ci_high", "p_better",
                  "p_ci_low", "p_ci_high", "points", "points_apart")

_INTS = ("seed", "timesteps", "episodes", "success", "fell")


def collect_evaluations(study_dir: str | Path) -> list[dict[str, Any]]:
    """Every finished run's training evaluations (``<variant>/seed_<s>/evaluations.csv`` of an ``ewip study``
    folder, the run's own ``run.json`` deciding what is finished), one row per run × evaluation."""
    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise FileNotFoundError(f"study folder not found: {study_dir}")
    rows: list[dict[str, Any]] = []
    columns, first = None, None
    for meta in sorted(study_dir.glob("*/seed_*/run.json")):
        try:
            status = json.loads(meta.read_text()).get("status")
        except (OSError, ValueError):
            status = None
        if status not in DONE_STATUSES:
            continue
        variant, seed = meta.parent.parent.name, int(meta.parent.name[len("seed_"):])
        header, table = read_table(meta.parent / "evaluations.csv", "evaluation table")
        if columns is None:
            columns, first = list(header), meta.parent
        elif list(header) != columns:   # another task's runs: their metrics are not comparable
            raise ValueError(f"{meta.parent / 'evaluations.csv'} has the columns {list(header)}, {first} has "
                             f"{columns}: one table holds the runs of one task")
        for _, r in table:
            rows.append({"variant": variant, "seed": seed, **{k: r[k] for k in columns}})
    if not rows:
        raise FileNotFoundError(f"no finished run with evaluations in {study_dir}: is it an 'ewip study' output folder?")
    return [_typed(r) for r in rows]


def read_evaluations(path: str | Path) -> list[dict[str, Any]]:
    """A collected evaluation table read back (checked: every column there, numbers where numbers go)."""
    header, table = read_table(path, "evaluation table")
    missing = set(COMMON_FIELDS) - set(header)
    if missing:
        raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
    out = []
    for line, r in table:
        try:
            out.append(_typed(r))
        except ValueError as err:
            raise ValueError(f"{path}, line {line}: {err}") from None
    if not out:
        raise ValueError(f"{path}: no evaluations (a header only)")
    return out


def _typed(r: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {"variant": str(r["variant"])}
    for k in (k for k in r if k != "variant"):
        v = float(r[k])
        if k in _INTS:
            if not v.is_integer():
                raise ValueError(f"{k} must be an integer, got {r[k]!r}")
            v = int(v)
        elif not np.isfinite(v):
            raise ValueError(f"{k} must be finite, got {r[k]!r}")
        out[k] = v
    return out


def metric_columns(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The metrics an evaluation table holds (its columns but the run's and the step's)."""
    return [k for k in (rows[0] if rows else {}) if k not in _NOT_METRICS]


def default_metrics(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The curves drawn by default: the return, the task's tracking error (the planar x error, the velocity
    task's v error) and the success rate."""
    columns = metric_columns(rows)
    error = next((m for m in ("tracking_rms_x", "rms_v") if m in columns), None)
    return ["return"] + ([error] if error else []) + ["success"]


def _by_variant(rows: Sequence[dict[str, Any]]) -> dict[str, dict[int, dict[int, dict[str, Any]]]]:
    """rows as variant -> seed -> timesteps -> row (a step evaluated twice in one run is an error)."""
    out: dict[str, dict[int, dict[int, dict[str, Any]]]] = {}
    for r in rows:
        runs = out.setdefault(r["variant"], {}).setdefault(int(r["seed"]), {})
        if int(r["timesteps"]) in runs:
            raise ValueError(f"{r['variant']} seed {r['seed']}: two evaluations at {r['timesteps']} env steps")
        runs[int(r["timesteps"])] = r
    return out


def _shared_steps(seeds: dict[int, dict[int, dict[str, Any]]]) -> list[int]:
    """The env steps at which every seed of a variant was evaluated."""
    steps = set.intersection(*(set(v) for v in seeds.values()))
    return sorted(steps)


def _smoothed(values: np.ndarray, window: int) -> np.ndarray:
    """Each column's trailing mean over the last ``window`` evaluations (fewer at the start)."""
    if window == 1:
        return values
    c = np.cumsum(np.pad(values, ((0, 0), (1, 0))), axis=1)
    k = np.arange(values.shape[1])
    lo = np.maximum(0, k + 1 - window)
    return (c[:, k + 1] - c[:, lo]) / (k + 1 - lo)


def learning_curves(rows: Sequence[dict[str, Any]], metrics: Sequence[str] = CURVE_METRICS, reps: int = 2000,
                    window: int = 1) -> list[dict[str, Any]]:
    """Per variant, metric and env step at which every seed was evaluated: the IQM over the seeds (the mean
    for ``success``) and its 95 % stratified-bootstrap CI (a seeds × 1 score matrix). ``window`` > 1 first
    replaces each seed's evaluation by its trailing mean over its last ``window`` evaluations (a training
    evaluation is one episode: the seed's own noise is smoothed before the seeds are aggregated)."""
    available = metric_columns(rows)
    bad = [m for m in metrics if m not in available]
    if bad:
        raise ValueError(f"unknown curve metric(s) {bad}; the table's metrics are {available}")
    if not isinstance(window, int) or isinstance(window, bool) or window < 1:
        raise ValueError(f"window must be a whole number of evaluations >= 1, got {window!r}")
    out = []
    for variant, seeds in sorted(_by_variant(rows).items()):
        steps = _shared_steps(seeds)
        for metric in metrics:
            per_seed = _smoothed(np.array([[float(seeds[s][t][metric]) for t in steps] for s in sorted(seeds)]),
                                 window)
            for j, step in enumerate(steps):
                scores = per_seed[:, j:j + 1]
                iqm, lo, hi = interval_estimate(scores, reps, aggregate=CURVE_AGGREGATE.get(metric, "iqm"))
                out.append({"variant": variant, "metric": metric, "timesteps": step, "n_seeds": len(seeds),
                            "window": window, "iqm": iqm, "ci_low": lo, "ci_high": hi})
    return out


def _seed_statistics(seeds: dict[int, dict[int, dict[str, Any]]], metric: str) -> dict[str, np.ndarray]:
    steps = _shared_steps(seeds)
    per_seed = np.array([[float(seeds[s][t][metric]) for t in steps] for s in sorted(seeds)])
    return {"final": per_seed[:, -1:], "curve_mean": per_seed.mean(axis=1, keepdims=True)}


def curve_summary(rows: Sequence[dict[str, Any]], pairs: Sequence[tuple[str, str]],
                  metrics: Sequence[str] = CURVE_METRICS, reps: int = 2000) -> list[dict[str, Any]]:
    """For each ``(base, variant)`` pair and metric: both variants' last evaluation and curve mean (IQM [CI]
    over seeds; the mean for ``success``), P(variant better than base) [CI] of each, and how many of the
    shared evaluation steps have disjoint 95 % CIs (``points_apart`` of ``points``)."""
    by = _by_variant(rows)
    missing = sorted({v for pair in pairs for v in pair} - set(by))
    if missing:
        raise ValueError(f"no evaluations of variant(s) {', '.join(missing)} (the table has {', '.join(sorted(by))})")
    curves = {(r["variant"], r["metric"], r["timesteps"]): r for r in learning_curves(
        [r for r in rows if r["variant"] in {v for p in pairs for v in p}], metrics, reps)}
    out = []
    for base, variant in pairs:
        shared = sorted(set(_shared_steps(by[base])) & set(_shared_steps(by[variant])))
        for metric in metrics:
            apart = sum(curves[base, metric, t]["ci_high"] < curves[variant, metric, t]["ci_low"]
                        or curves[variant, metric, t]["ci_high"] < curves[base, metric, t]["ci_low"] for t in shared)
            agg = CURVE_AGGREGATE.get(metric, "iqm")
            mine, theirs = _seed_statistics(by[variant], metric), _seed_statistics(by[base], metric)
            for statistic in ("final", "curve_mean"):
                for name, stats in ((base, theirs), (variant, mine)):
                    iqm, lo, hi = interval_estimate(stats[statistic], reps, aggregate=agg)
                    row = {"variant": name, "base": base, "metric": metric, "statistic": statistic,
                           "n_seeds": len(stats[statistic]), "iqm": iqm, "ci_low": lo, "ci_high": hi,
                           "p_better": "", "p_ci_low": "", "p_ci_high": "", "points": len(shared),
                           "points_apart": apart}
                    if name == variant:
                        p, plo, phi = probability_of_improvement(stats[statistic], theirs[statistic],
                                                                 higher_is_better=metric in CURVE_HIGHER_IS_BETTER,
                                                                 reps=reps)
                        row.update(p_better=p, p_ci_low=plo, p_ci_high=phi)
                    out.append(row)
    return out


_TITLES = {"return": "evaluation return (IQM)", "tracking_rms_x": "RMS x error [m] (IQM)",
           "success": "success (mean)", "final_error_x": "final x error [m] (IQM)", "fell": "fell (mean)",
           "rms_v": "RMS v error [m/s] (IQM)", "rms_omega": "RMS ω error [rad/s] (IQM)",
           "rms_h": "RMS h error [m] (IQM)"}


def plot_learning_curves(curves: Sequence[dict[str, Any]], path: str | Path, pairs: Sequence[tuple[str, str]],
                         metrics: Sequence[str] = CURVE_METRICS, labels: dict[str, str] | None = None) -> Path:
    """One row of panels per pair of variants, one panel per metric: each variant's IQM against env steps
    with its 95 % CI shaded (the mean for ``success``)."""
    plt = pyplot()
    labels = labels or {}
    fig, axes = plt.subplots(len(pairs), len(metrics), figsize=(4.4 * len(metrics), 3.2 * len(pairs)), squeeze=False)
    for row, pair in zip(axes, pairs):
        for ax, metric in zip(row, metrics):
            for k, variant in enumerate(pair):
                pts = sorted((c for c in curves if c["variant"] == variant and c["metric"] == metric),
                             key=lambda c: c["timesteps"])
                if not pts:
                    raise ValueError(f"no curve of {variant} ({metric})")
                x = np.array([c["timesteps"] for c in pts], dtype=float)
                ax.plot(x, [c["iqm"] for c in pts], color=f"C{k}", lw=1.8,
                        label=f"{labels.get(variant, variant)} (n={pts[0]['n_seeds']})")
                ax.fill_between(x, [c["ci_low"] for c in pts], [c["ci_high"] for c in pts], color=f"C{k}", alpha=0.25)
            window = pts[0].get("window", 1) if pts else 1
            ax.set_title(f"{' vs '.join(pair)}: {_TITLES.get(metric, metric)}"
                         + (f", mean of last {window} evals" if int(window) > 1 else ""), fontsize=9)
            ax.set_xlabel("env steps")
            ax.grid(alpha=0.3)
            if metric == "tracking_rms_x" or metric.startswith("rms_"):
                ax.set_yscale("log")
            ax.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)
