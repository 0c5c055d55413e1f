"""Results over seeds: IQM with stratified-bootstrap confidence intervals, and probability of improvement.

Two steps, so that the numbers can be regenerated from small committed files:

1. :func:`evaluate_study` runs every trained run of a study (``ewip study`` output) in PyBullet
   from several evaluation starts (and, for the tracking protocol, on held-out references) and
   writes one row per run × episode (``episodes.csv``). This needs the run folders.
2. :func:`statistics_table` reads such episode tables and aggregates each metric with rliable:
   the interquartile mean over seeds × evaluation episodes, its 95 % stratified bootstrap CI,
   and :func:`probability_of_improvement` between variants. ``ewip stats`` does both.

Scores are rliable's (runs × tasks) matrix per variant (:func:`score_matrix`). The table's ``iqm``
column is the interquartile mean, except for ``success_rate``, whose aggregate is the mean (the
rate itself). Lower is better for every metric except ``success_rate``.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ["METRICS", "HIGHER_IS_BETTER", "score_matrix", "interval_estimate", "probability_of_improvement",
           "statistics_table", "evaluate_study", "main"]

#: Metrics aggregated, with the episode-table column each comes from.
METRICS = ("rms_x_error", "final_x_error", "success_rate", "energy", "smoothness")
HIGHER_IS_BETTER = {"success_rate"}
#: A rate is aggregated as a mean (the IQM of 0/1 outcomes is 0 or 1); everything else as the IQM.
AGGREGATE = {"success_rate": "mean"}
EPISODE_FIELDS = ("protocol", "config", "variant", "seed", "episode", "reference", "rms_x_error", "final_x_error",
                  "success", "fell", "energy", "smoothness", "max_abs_theta_final_hold", "max_x_dot", "settle_time")
STAT_FIELDS = ("protocol", "config", "variant", "metric", "n_seeds", "n_episodes", "iqm", "ci_low", "ci_high")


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
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores)])


def _mean(scores: np.ndarray) -> np.ndarray:
    return np.array([float(np.mean(scores))])


def interval_estimate(scores: np.ndarray, reps: int = 2000, seed: int = 0, aggregate: str = "iqm"
                      ) -> tuple[float, float, float]:
    """IQM (or the mean: ``aggregate="mean"``, for rates) and its 95 % stratified bootstrap CI (rliable)
    of a (runs × tasks) matrix."""
    from rliable import library as rly

    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 2 or scores.size == 0 or not np.all(np.isfinite(scores)):
        raise ValueError(f"interval_estimate: need a finite (runs × tasks) matrix, got shape {scores.shape}")
    if aggregate not in ("iqm", "mean"):
        raise ValueError(f"aggregate must be 'iqm' or 'mean', got {aggregate!r}")
    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    point, interval = rly.get_interval_estimates({"x": scores}, _iqm if aggregate == "iqm" else _mean, reps=reps)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def probability_of_improvement(x: np.ndarray, y: np.ndarray, higher_is_better: bool = False, reps: int = 2000,
                               seed: int = 0) -> tuple[float, float, float]:
    """P(X better than Y) over runs × tasks (rliable), with its 95 % stratified bootstrap CI.

    ``x`` and ``y`` must have the same number of tasks (columns)."""
    from rliable import library as rly, metrics

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 2 or y.ndim != 2 or x.shape[1] != y.shape[1]:
        raise ValueError(f"probability_of_improvement: need (runs × tasks) matrices with equal tasks, "
                         f"got {x.shape} and {y.shape}")
    sign = 1.0 if higher_is_better else -1.0
    np.random.seed(seed)
    point, interval = rly.get_interval_estimates({"p": (sign * x, sign * y)}, metrics.probability_of_improvement,
                                                 reps=reps)
    lo, hi = np.ravel(interval["p"])
    return float(point["p"]), float(lo), float(hi)


def read_episodes(paths: Iterable[str | Path]) -> list[dict[str, str]]:
    rows: list[dict[str, str]] = []
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"episode table not found: {path}")
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = set(EPISODE_FIELDS) - set(reader.fieldnames or ())
            if missing:
                raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
            rows += list(reader)
    return rows


def statistics_table(rows: Sequence[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """One row per protocol × config × variant × metric: IQM and 95 % CI."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["protocol"], r["config"], r["variant"]), []).append(r)
    out = []
    for (protocol, config, variant), group in sorted(groups.items()):
        for metric in METRICS:
            m = score_matrix(group, metric)
            iqm, lo, hi = interval_estimate(m, reps, aggregate=AGGREGATE.get(metric, "iqm"))
            out.append({"protocol": protocol, "config": config, "variant": variant, "metric": metric,
                        "n_seeds": len({r["seed"] for r in group}), "n_episodes": int(len(group)), "iqm": iqm,
                        "ci_low": lo, "ci_high": hi})
    return out


def write_table(rows: Sequence[dict[str, Any]], path: Path, fields: Sequence[str]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items() if k in fields})


def plot_statistics(stats: Sequence[dict[str, Any]], path: Path, metrics: Sequence[str] = ("rms_x_error",
                    "final_x_error", "success_rate", "energy")) -> Path:
    """IQM with 95 % CI bars per variant and metric, the way rliable draws aggregate metrics."""
    from .plotting import pyplot, save_figure

    plt = pyplot()
    labels = sorted({(r["protocol"], r["config"], r["variant"]) for r in stats})
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 0.45 * len(labels) + 1.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for y, label in enumerate(labels):
            (r,) = [s for s in stats if (s["protocol"], s["config"], s["variant"]) == label and s["metric"] == metric]
            ax.barh(y, r["ci_high"] - r["ci_low"], left=r["ci_low"], height=0.6, alpha=0.6, color=f"C{y % 10}")
            ax.plot([r["iqm"]] * 2, [y - 0.3, y + 0.3], color="k", lw=2)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels([f"{v} ({p}, {c})" for p, c, v in labels] if ax is axes[0][0] else [])
        ax.set_title(f"{metric} ({'mean' if AGGREGATE.get(metric) == 'mean' else 'IQM'}, 95 % CI)")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


# --------------------------------------------------------------------------- evaluation of runs
@dataclass(frozen=True)
class EvalPlan:
    """How a study's runs are evaluated: ``n_starts`` starts from the env's start noise on each reference."""

    protocol: str
    config: str
    n_starts: int = 8
    held_out: int = 0          # tracking protocol: references drawn from ReferenceFamily with seed_base
    seed_base: int = 10_000    # a seed that training never used
    backend: str = "pybullet"  # "analytic" too, to compare a policy across the two (sim-to-sim)


def evaluate_policy(controller_factory, plan: EvalPlan, variant: str, seed: int, trajectory=None) -> list[dict[str, Any]]:
    """Episode rows of one trained policy: ``controller_factory(trajectory)`` gives its controller. The
    references: ``plan.held_out`` drawn ones, else ``trajectory`` (default: the paper's)."""
    from .evaluation.metrics import metrics
    from .runner import run_episode
    from .task import DEFAULT_START
    from .trajectory import PAPER_TRAJECTORY, ReferenceFamily

    refs = [(getattr(trajectory, "name", "paper"), trajectory or PAPER_TRAJECTORY)]
    if plan.held_out:
        rng = np.random.default_rng([plan.seed_base, 0])  # apart from the starts' streams
        refs = [(f"held_out_{k}", ReferenceFamily().sample(rng, name=f"held_out_{k}")) for k in range(plan.held_out)]
    rows = []
    for ref_name, traj in refs:
        controller = controller_factory(traj)
        for k in range(plan.n_starts):
            log = run_episode(controller, traj, initial_state=DEFAULT_START, seed=plan.seed_base + k,
                              backend=plan.backend)
            m = metrics(log)
            hold = log.t >= (traj.times[-2] if len(traj.times) > 2 else 0.0)
            rows.append({"protocol": plan.protocol, "config": plan.config, "variant": variant, "seed": seed,
                         "episode": len(rows), "reference": ref_name, "rms_x_error": m["rms_x_error"],
                         "final_x_error": m["final_x_error"], "success": int(m["success"]), "fell": int(m["fell"]),
                         "energy": m["wheel_energy"], "smoothness": m["smoothness"],
                         "max_abs_theta_final_hold": float(np.max(np.abs(log.state[hold, 2]))) if hold.any() else math.nan,
                         "max_x_dot": m["max_x_dot"], "settle_time": m["settle_time"]})
    return rows


def evaluate_study(study_dir: str | Path, plan: EvalPlan, which: str = "best_success") -> list[dict[str, Any]]:
    """Evaluate every finished run of an ``ewip study`` folder (its ``summary.csv``)."""
    from .controllers import load_policy
    from .training.export import export_policy

    study_dir = Path(study_dir)
    summary = study_dir / "summary.csv"
    if not summary.is_file():
        raise FileNotFoundError(f"no summary.csv in {study_dir}: is it an 'ewip study' output folder?")
    with open(summary, newline="") as f:
        runs = [r for r in csv.DictReader(f) if r["status"] in ("finished", "stopped")]
    rows = []
    for r in runs:
        run_dir = Path(r["run_dir"])
        if not run_dir.exists():
            # summary.csv names run folders relative to where the study ran; the layout is DIR/<variant>/seed_<s>
            run_dir = study_dir / r["variant"] / f"seed_{r['seed']}"
        if not run_dir.exists():
            raise FileNotFoundError(f"{summary}: run folder {r['run_dir']} not found (also not under {study_dir})")
        dest = run_dir / "policy"
        if not (dest / "policy.json").exists():
            choice = which if (run_dir / which).exists() else "final_model"
            export_policy(run_dir, dest, which=choice)
        rows += evaluate_policy(lambda traj, d=dest: load_policy(d, trajectory=traj), plan, r["variant"], int(r["seed"]))
    return rows


def evaluate_controllers(config_path: str | Path, plan: EvalPlan, policy_root: str | Path | None = None
                         ) -> list[dict[str, Any]]:
    """Episode rows of every controller of an evaluation config (e.g. the shipped policies, the MPC and
    the LQR of ``eval/paper.yaml``), each as one "seed" evaluated from ``plan.n_starts`` starts."""
    from .evaluation.config import build_controllers, load_eval_config

    config = load_eval_config(config_path, policy_root=policy_root)
    rows = []
    for spec in config.controllers:
        one = type(config)(controllers=(spec,), trajectory=config.trajectory, physics_dt=config.physics_dt,
                           policy_root=config.policy_root)
        rows += evaluate_policy(lambda traj, c=one: build_controllers(c, traj)[0], plan, spec.name, 0,
                                trajectory=config.trajectory)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip stats", description=(
        "Statistics over seeds (IQM, 95 % stratified bootstrap CI) from episode tables; with --evaluate, "
        "first evaluate a study's runs into an episode table."))
    p.add_argument("episodes", nargs="+", help="episode CSV tables (docs/data/*_episodes.csv)")
    p.add_argument("--evaluate", metavar="STUDY_DIR", default=None,
                   help="evaluate this study's runs first and write the (single) episode table given")
    p.add_argument("--evaluate-config", metavar="EVAL_YAML", default=None,
                   help="evaluate every controller of an eval config (one seed each) into the episode table given")
    p.add_argument("--protocol", choices=("paper", "tracking", "shipped"), default="paper")
    p.add_argument("--config", choices=("tuned", "paper", "shipped"), default="tuned")
    p.add_argument("--starts", type=int, default=8, help="evaluation starts per reference")
    p.add_argument("--held-out", type=int, default=0, help="held-out references (tracking protocol)")
    p.add_argument("--out", default="docs/data/rl_statistics.csv")
    p.add_argument("--figure", default="docs/img/rl_statistics.png")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    args = p.parse_args(argv)
    if args.starts < 1 or args.held_out < 0 or args.reps < 100:
        p.error("--starts must be >= 1, --held-out >= 0 and --reps >= 100")
    if (args.evaluate or args.evaluate_config) and (len(args.episodes) != 1 or (args.evaluate and args.evaluate_config)):
        p.error("--evaluate / --evaluate-config write one episode table: give exactly one path, and only one of them")
    try:
        if args.evaluate is not None:
            rows = evaluate_study(args.evaluate, EvalPlan(args.protocol, args.config, args.starts, args.held_out))
            write_table(rows, Path(args.episodes[0]), EPISODE_FIELDS)
            print(f"[stats] {len(rows)} episodes -> {args.episodes[0]}")
        if args.evaluate_config is not None:
            rows = evaluate_controllers(args.evaluate_config, EvalPlan(args.protocol, args.config, args.starts,
                                                                       args.held_out))
            write_table(rows, Path(args.episodes[0]), EPISODE_FIELDS)
            print(f"[stats] {len(rows)} episodes -> {args.episodes[0]}")
        stats = statistics_table(read_episodes(args.episodes), reps=args.reps)
    except (FileNotFoundError, ValueError) as err:
        print(f"ewip stats: {err}", file=sys.stderr)
        return 2
    write_table(stats, Path(args.out), STAT_FIELDS)
    plot_statistics(stats, Path(args.figure))
    for r in stats:
        print(f"{r['protocol']:8s} {r['config']:6s} {r['variant']:18s} {r['metric']:14s} n={r['n_seeds']:2d} "
              f"IQM {r['iqm']:.4g} [{r['ci_low']:.4g}, {r['ci_high']:.4g}]")
    print(f"[stats] {args.out}, {args.figure}")
    return 0
