"""Aggregates over seeds: rliable's (runs x tasks) score matrices, IQM / mean with stratified-bootstrap CIs, and probability of improvement."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .tables import evaluation_of

#: Metrics aggregated, with the episode-table column each comes from.
METRICS = ("rms_x_error", "final_x_error", "success_rate", "energy", "smoothness")


HIGHER_IS_BETTER = {"success_rate"}


#: A rate is aggregated as a mean (the IQM of 0/1 outcomes is 0 or 1); everything else as the IQM.
AGGREGATE = {"success_rate": "mean"}


STAT_FIELDS = ("protocol", "config", "variant", "evaluation", "metric", "n_seeds", "n_episodes", "iqm", "ci_low",
               "ci_high")
#: The columns of :func:`improvement_table`: P(variant better than base) per evaluation and metric.
IMPROVEMENT_FIELDS = ("protocol", "config", "variant", "base", "evaluation", "metric", "n_seeds", "n_base_seeds",
                      "probability", "ci_low", "ci_high")


def score_matrix(rows: Sequence[dict[str, Any]], metric: str) -> np.ndarray:
    """The scores of one variant's episode rows as rliable's (runs × tasks) matrix.

    With several seeds the runs are the seeds and the tasks the evaluation episodes (the same
    starts for every seed), so the stratified bootstrap resamples seeds; with one seed the
    episodes themselves are the runs of a single task (``n × 1``). ``success_rate`` uses each
    episode's 0/1 success."""
    key = "success" if metric == "success_rate" else metric
    seeds = sorted({int(r["seed"]) for r in rows})
    by_seed = {s: sorted((r for r in rows if int(r["seed"]) == s), key=lambda r: int(r["episode"])) for s in seeds}
    if len(seeds) == 1:
        return np.array([[float(r[key])] for r in by_seed[seeds[0]]])
    n = {len(v) for v in by_seed.values()}
    if len(n) != 1:
        raise ValueError(f"{metric}: every seed needs the same number of evaluation episodes, got {sorted(n)}")
    return np.array([[float(r[key]) for r in by_seed[s]] for s in seeds])


def _iqm(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics  # rliable (arch, pandas: seconds) only when statistics are computed

    return np.array([metrics.aggregate_iqm(scores)])


def _mean(scores: np.ndarray) -> np.ndarray:
    return np.array([float(np.mean(scores))])


def interval_estimate(scores: np.ndarray, reps: int = 2000, seed: int = 0, aggregate: str = "iqm"
                      ) -> tuple[float, float, float]:
    """IQM (or the mean: ``aggregate="mean"``, for rates) and its 95 % stratified bootstrap CI (rliable)
    of a (runs × tasks) matrix."""
    from rliable import library as rly  # as in _iqm: only when statistics are computed

    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.size == 0 or not np.all(np.isfinite(scores)):
        raise ValueError(f"interval_estimate: need a finite (runs × tasks) matrix, got shape {scores.shape}")
    if aggregate not in ("iqm", "mean"):
        raise ValueError(f"aggregate must be 'iqm' or 'mean', got {aggregate!r}")
    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    point, interval = rly.get_interval_estimates({"x": scores}, _iqm if aggregate == "iqm" else _mean, reps=reps)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def _improvement(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """rliable's probability of improvement of (…, runs × tasks) ``x`` over ``y``: per task the
    Mann–Whitney U of ``x > y`` (ties count ½) over the run pairs, averaged over tasks."""
    d = x[..., :, None, :] - y[..., None, :, :]
    return ((d > 0) + 0.5 * (d == 0)).mean(axis=(-3, -2)).mean(axis=-1)


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_is_better: bool = False, reps: int = 2000,
                               seed: int = 0) -> tuple[float, float, float]:
    """P(X better than Y) over runs × tasks, with its 95 % stratified bootstrap CI.

    rliable's metric and its bootstrap (``StratifiedIndependentBootstrap``: each matrix's runs resampled
    with replacement within each task, independently; percentile interval), vectorized in numpy: rliable
    loops over tasks and replications in Python, ~40 s for a 3 × 24 comparison at 2,000 replications,
    which an ablation makes by the hundred. The point estimate is rliable's exactly.

    ``x`` and ``y`` must have the same number of tasks (columns). A one-seed variant's ``n × 1`` matrix
    against a multi-seed one's: both are read as episodes of one task (the seeds' episodes pooled), the
    only comparison one seed allows."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim == 2 and y.ndim == 2 and x.shape[1] != y.shape[1] and 1 in (x.shape[1], y.shape[1]):
        x, y = x.reshape(-1, 1), y.reshape(-1, 1)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1] or 0 in x.shape or 0 in y.shape:
        raise ValueError(f"probability_of_improvement: need (runs × tasks) matrices with equal tasks, "
                         f"got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError("probability_of_improvement: the scores must be finite")
    if not higher_is_better:
        x, y = -x, -y
    rng = np.random.default_rng(seed)
    tasks = np.arange(x.shape[1])
    boot = []
    for start in range(0, reps, 250):   # in blocks: (block, runs_x, runs_y, tasks) stays small
        n = min(250, reps - start)
        xb = x[rng.integers(0, x.shape[0], (n, x.shape[0], x.shape[1])), tasks]
        yb = y[rng.integers(0, y.shape[0], (n, y.shape[0], y.shape[1])), tasks]
        boot.append(_improvement(xb, yb))
    lo, hi = np.percentile(np.concatenate(boot), [2.5, 97.5])
    return float(_improvement(x, y)), float(lo), float(hi)


def _groups(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, str, str, str], list[dict[str, Any]]]:
    """Episode rows by (protocol, config, variant, evaluation): what one statistics row aggregates."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        key = (r["protocol"], r["config"], r["variant"], r.get("evaluation") or evaluation_of(r["reference"]))
        groups.setdefault(key, []).append(r)
    return groups


def statistics_table(rows: Sequence[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """One row per protocol × config × variant × evaluation × metric: IQM and 95 % CI."""
    groups = _groups(rows)
    out = []
    for (protocol, config, variant, evaluation), group in sorted(groups.items()):
        for metric in METRICS:
            m = score_matrix(group, metric)
            iqm, lo, hi = interval_estimate(m, reps, aggregate=AGGREGATE.get(metric, "iqm"))
            out.append({"protocol": protocol, "config": config, "variant": variant, "evaluation": evaluation,
                        "metric": metric,
                        "n_seeds": len({r["seed"] for r in group}), "n_episodes": int(len(group)), "iqm": iqm,
                        "ci_low": lo, "ci_high": hi})
    return out


def improvement_table(rows: Sequence[dict[str, Any]], bases: Sequence[str], reps: int = 2000) -> list[dict[str, Any]]:
    """P(variant better than base) with its 95 % CI, for every variant against every base variant in
    ``bases`` of the same protocol, config and evaluation (the ablation's levers against today's
    configuration), per metric. Lower is better except for ``success_rate``.

    Every base must have rows; a variant is not compared with itself, nor with a base it shares no
    evaluation with."""
    groups = _groups(rows)
    variants = {v for (_, _, v, _) in groups}
    missing = [b for b in bases if b not in variants]
    if missing:
        raise ValueError(f"improvement: no episodes of base variant(s) {', '.join(missing)} "
                         f"(the variants here: {', '.join(sorted(variants))})")
    out = []
    for (protocol, config, variant, evaluation), group in sorted(groups.items()):
        for base in bases:
            other = groups.get((protocol, config, base, evaluation))
            if base == variant or other is None:
                continue
            for metric in METRICS:
                p, lo, hi = probability_of_improvement(score_matrix(group, metric), score_matrix(other, metric),
                                                       higher_is_better=metric in HIGHER_IS_BETTER, reps=reps)
                out.append({"protocol": protocol, "config": config, "variant": variant, "base": base,
                            "evaluation": evaluation, "metric": metric, "n_seeds": len({r["seed"] for r in group}),
                            "n_base_seeds": len({r["seed"] for r in other}), "probability": p, "ci_low": lo,
                            "ci_high": hi})
    return out
