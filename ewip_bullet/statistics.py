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

import csv
import hashlib
import json
import math
import os
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ["METRICS", "HIGHER_IS_BETTER", "score_matrix", "interval_estimate", "probability_of_improvement",
           "statistics_table", "seed_ranking", "median_seed", "tracking_targets", "evaluate_study", "ship_median_seed"]

#: Metrics aggregated, with the episode-table column each comes from.
METRICS = ("rms_x_error", "final_x_error", "success_rate", "energy", "smoothness")
HIGHER_IS_BETTER = {"success_rate"}
#: A rate is aggregated as a mean (the IQM of 0/1 outcomes is 0 or 1); everything else as the IQM.
AGGREGATE = {"success_rate": "mean"}
EPISODE_FIELDS = ("protocol", "config", "variant", "seed", "episode", "evaluation", "reference", "rms_x_error",
                  "final_x_error", "success", "fell", "energy", "smoothness", "max_abs_theta_final_hold",
                  "abs_theta_last_second", "max_x_dot", "settle_time")
STAT_FIELDS = ("protocol", "config", "variant", "evaluation", "metric", "n_seeds", "n_episodes", "iqm", "ci_low",
               "ci_high")
#: Columns an episode table may lack (tables written before they existed): their value when absent.
OPTIONAL_FIELDS = {"evaluation": None, "abs_theta_last_second": "nan"}
#: What an episode was evaluated on (the ``evaluation`` column): the paper trajectory, held-out references
#: of the tracking protocol, or a robustness scenario's name (on the paper trajectory).
PAPER_EVALUATION, HELD_OUT_EVALUATION = "paper_trajectory", "held_out"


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
    seen: dict[tuple, str] = {}  # across the tables: an episode read twice would count twice
    for path in paths:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"episode table not found: {path}")
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = set(EPISODE_FIELDS) - set(reader.fieldnames or ()) - set(OPTIONAL_FIELDS)
            if missing:
                raise ValueError(f"{path}: missing column(s) {sorted(missing)}")
            before = len(rows)
            for line, r in enumerate(reader, start=2):
                for key, default in OPTIONAL_FIELDS.items():
                    if r.get(key) in (None, ""):
                        r[key] = default if default is not None else _evaluation_of(r["reference"])
                _check_episode_row(r, f"{path}, line {line}")
                key = tuple(r[k] for k in ("protocol", "config", "variant", "seed", "evaluation", "reference", "episode"))
                if key in seen:
                    raise ValueError(f"{path}, line {line}: the same episode as {seen[key]} "
                                     f"(protocol, config, variant, seed, evaluation, reference, episode = {key})")
                seen[key] = f"{path}, line {line}"
                rows.append(r)
            if len(rows) == before:
                raise ValueError(f"{path}: no episodes (a header only)")
    return rows


def _check_episode_row(r: dict[str, str], where: str) -> None:
    """An episode row's values as data: 0/1 flags, finite non-negative errors and energies, an integer seed."""
    def num(key: str, allow_nan: bool = False) -> float:
        try:
            v = float(r[key])
        except (TypeError, ValueError):
            raise ValueError(f"{where}: {key} must be a number, got {r[key]!r}") from None
        if math.isnan(v) and allow_nan:
            return v
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"{where}: {key} must be finite and >= 0, got {r[key]!r}")
        return v

    for key in ("success", "fell"):
        if r[key] not in ("0", "1"):
            raise ValueError(f"{where}: {key} must be 0 or 1, got {r[key]!r}")
    if r["success"] == "1" and r["fell"] == "1":
        raise ValueError(f"{where}: success 1 with fell 1: an episode that fell is no success")
    for key in ("rms_x_error", "final_x_error", "energy", "smoothness"):
        num(key)
    for key in ("max_abs_theta_final_hold", "abs_theta_last_second", "max_x_dot", "settle_time"):
        num(key, allow_nan=True)  # nan: not defined for that episode (it fell, or never settled)
    if r["seed"] != "all":
        try:
            int(r["seed"])
        except ValueError:
            raise ValueError(f"{where}: seed must be an integer, got {r['seed']!r}") from None


def _evaluation_of(reference: str) -> str:
    return HELD_OUT_EVALUATION if reference.startswith("held_out") else PAPER_EVALUATION


def statistics_table(rows: Sequence[dict[str, Any]], reps: int = 2000) -> list[dict[str, Any]]:
    """One row per protocol × config × variant × evaluation × metric: IQM and 95 % CI."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        key = (r["protocol"], r["config"], r["variant"], r.get("evaluation") or _evaluation_of(r["reference"]))
        groups.setdefault(key, []).append(r)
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


def write_table(rows: Sequence[dict[str, Any]], path: Path, fields: Sequence[str]) -> None:
    """Write a CSV through a temporary file and a rename: a crash leaves the old table whole."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(fields))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items() if k in fields})
    os.replace(tmp, path)


def plot_statistics(stats: Sequence[dict[str, Any]], path: Path, metrics: Sequence[str] = ("rms_x_error",
                    "final_x_error", "success_rate", "energy"),
                    evaluations: Sequence[str] = (PAPER_EVALUATION, HELD_OUT_EVALUATION)) -> Path:
    """IQM with 95 % CI bars per variant and metric, the way rliable draws aggregate metrics (the
    ``evaluations`` given: by default the paper trajectory and the held-out references)."""
    from .plotting import pyplot, save_figure

    plt = pyplot()
    stats = [r for r in stats if r["evaluation"] in evaluations] or list(stats)
    labels = sorted({(r["protocol"], r["config"], r["variant"], r["evaluation"]) for r in stats})
    fig, axes = plt.subplots(1, len(metrics), figsize=(4.2 * len(metrics), 0.45 * len(labels) + 1.6), squeeze=False)
    for ax, metric in zip(axes[0], metrics):
        for y, label in enumerate(labels):
            (r,) = [s for s in stats if (s["protocol"], s["config"], s["variant"], s["evaluation"]) == label
                    and s["metric"] == metric]
            ax.barh(y, r["ci_high"] - r["ci_low"], left=r["ci_low"], height=0.6, alpha=0.6, color=f"C{y % 10}")
            ax.plot([r["iqm"]] * 2, [y - 0.3, y + 0.3], color="k", lw=2)
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels([f"{v} ({p}, {c}; {e.replace('_', ' ')})" for p, c, v, e in labels]
                           if ax is axes[0][0] else [])
        ax.set_title(f"{metric} ({'mean' if AGGREGATE.get(metric) == 'mean' else 'IQM'}, 95 % CI)")
        ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def seed_ranking(rows: Sequence[dict[str, Any]], evaluation: str | None = None) -> list[tuple[int, float, float]]:
    """The seeds of one variant's rows, best first: ``(seed, success rate, median RMS x error)``, ranked
    by success rate, then by the median RMS (on ``evaluation`` only, when given)."""
    rows = [r for r in rows if evaluation is None or r["evaluation"] == evaluation]
    ranked = []
    for seed in sorted({int(r["seed"]) for r in rows}):
        mine = [r for r in rows if int(r["seed"]) == seed]
        ranked.append((seed, float(np.mean([float(r["success"]) for r in mine])),
                       float(np.median([float(r["rms_x_error"]) for r in mine]))))
    return sorted(ranked, key=lambda t: (-t[1], t[2], t[0]))


def ranking_evaluation(rows: Sequence[dict[str, Any]]) -> str:
    """The evaluation a variant's seeds are ranked on: the held-out references when it has them (the
    tracking protocol), else the paper trajectory."""
    return HELD_OUT_EVALUATION if any(r["evaluation"] == HELD_OUT_EVALUATION for r in rows) else PAPER_EVALUATION


def median_seed(rows: Sequence[dict[str, Any]], evaluation: str | None = None) -> int:
    """The median seed by :func:`seed_ranking`: the run a study ships, typical of its configuration
    rather than its luckiest seed. With an even count it is the better of the two middle ones."""
    ranked = seed_ranking(rows, evaluation)
    if not ranked:
        raise ValueError("median_seed: no episodes")
    return ranked[(len(ranked) - 1) // 2][0]


#: The tracking protocol's targets for a shipped policy (issue: "RL controllers that track any reference").
TRACKING_TARGETS = (
    ("held-out success", ">=", 0.95),
    ("held-out median RMS x error / LQR's", "<=", 1.0),
    ("paper trajectory median RMS x error [m]", "<=", 0.05),
    ("worst robustness-scenario success", ">=", 0.90),
    ("final hold median |theta|, last second, runs that did not fall [rad]", "<=", 0.03),
    ("held-out median energy / MPC's", "<=", 3.0),
)


def tracking_targets(rows: Sequence[dict[str, Any]], variant: str, seed: int | None = None,
                     lqr: str = "LQR", mpc: str = "MPC (preview)", config: str = "tuned") -> list[dict[str, Any]]:
    """The tracking targets of one tracking-protocol variant (one ``seed``, or all its seeds), each with
    its value and whether it is met; the LQR and MPC rows (same held-out references and starts) are
    the baselines. Also reported, without a target: the smoothness (mean |Δτ| per step)."""
    def pick(v, ev, sd=None, cfg=None):
        return [r for r in rows if r["variant"] == v and r["evaluation"] == ev and (sd is None or int(r["seed"]) == sd)
                and (cfg is None or r["config"] == cfg) and r["protocol"] == "tracking"]

    def med(rs, key, skip_nan=False):
        vals = [float(r[key]) for r in rs]
        vals = [v for v in vals if not (skip_nan and math.isnan(v))]
        return float(np.median(vals)) if vals else math.nan

    mine = [r for r in rows if r["variant"] == variant and r["protocol"] == "tracking" and r["config"] == config
            and (seed is None or int(r["seed"]) == seed)]
    held = pick(variant, HELD_OUT_EVALUATION, seed, config)
    paper = pick(variant, PAPER_EVALUATION, seed, config)
    scenarios = sorted({r["evaluation"] for r in mine} - {HELD_OUT_EVALUATION, PAPER_EVALUATION})
    lqr_held, mpc_held = pick(lqr, HELD_OUT_EVALUATION), pick(mpc, HELD_OUT_EVALUATION)
    if not held or not lqr_held or not mpc_held:
        raise ValueError(f"tracking_targets: need held-out episodes of {variant!r} ({config}), {lqr!r} and {mpc!r}")
    for base in (lqr_held, mpc_held):  # "on the same runs": the same references, the same starts per reference
        if {r["reference"] for r in base} != {r["reference"] for r in held} or \
                len(base) * len({r["seed"] for r in held}) != len(held) * len({r["seed"] for r in base}):
            raise ValueError(f"tracking_targets: {variant!r} and {base[0]['variant']!r} were not evaluated on the same "
                             "held-out references and starts (evaluate both with the same --held-out/--starts)")
    scen = {sc: float(np.mean([float(r["success"]) for r in pick(variant, sc, seed, config)])) for sc in scenarios}
    values = (
        float(np.mean([float(r["success"]) for r in held])),
        med(held, "rms_x_error") / med(lqr_held, "rms_x_error"),
        med(paper, "rms_x_error") if paper else math.nan,
        min(scen.values()) if scen else math.nan,
        med(held + paper, "abs_theta_last_second", skip_nan=True),
        med(held, "energy") / med(mpc_held, "energy"),
    )
    out = []
    for (name, op, target), value in zip(TRACKING_TARGETS, values):
        met = (value >= target) if op == ">=" else (value <= target)
        out.append({"variant": variant, "config": config, "seed": "all" if seed is None else seed, "target": name,
                    "goal": f"{op} {target:g}", "value": value, "met": bool(met) and math.isfinite(value)})
    detail = [(f"success under {sc}", v) for sc, v in scen.items()]
    detail += [("held-out median RMS x error [m]", med(held, "rms_x_error")),
               ("LQR held-out median RMS x error [m]", med(lqr_held, "rms_x_error")),
               ("held-out median energy [J]", med(held, "energy")),
               ("MPC held-out median energy [J]", med(mpc_held, "energy")),
               ("held-out median smoothness, mean |dtau| per step [N*m]", med(held, "smoothness")),
               ("LQR held-out median smoothness [N*m]", med(lqr_held, "smoothness")),
               ("final hold median max |theta| (whole final hold) [rad]",
                med(held + paper, "max_abs_theta_final_hold", skip_nan=True)),
               ("held-out falls", float(sum(int(r["fell"]) for r in held)))]
    out += [{"variant": variant, "config": config, "seed": "all" if seed is None else seed, "target": name, "goal": "",
             "value": value, "met": ""} for name, value in detail]
    return out


TARGET_FIELDS = ("variant", "config", "seed", "target", "goal", "value", "met")


# --------------------------------------------------------------------------- evaluation of runs
@dataclass(frozen=True)
class EvalPlan:
    """How a study's runs are evaluated: ``n_starts`` starts from the env's start noise on each reference.

    The paper protocol evaluates on the paper trajectory. The tracking protocol evaluates on
    ``held_out`` references drawn from :class:`~ewip_bullet.trajectory.ReferenceFamily` with a seed that
    training never used, and (``paper=True``) on the paper trajectory too, from ``paper_starts``
    starts (default ``n_starts``); ``scenarios`` adds the robustness scenarios
    (:func:`ewip_bullet.evaluation.robustness.scenario` names, on the paper trajectory,
    ``scenario_starts`` starts each; the push is :class:`~ewip_bullet.evaluation.config.RobustnessSpec`'s
    default: 0.5–1 × 0.04 N·s on the bob at the trajectory's middle, as ``eval/paper.yaml`` sets it)."""

    protocol: str
    config: str
    n_starts: int = 8
    held_out: int = 0          # tracking protocol: references drawn from ReferenceFamily with seed_base
    seed_base: int = 10_000    # a seed that training never used
    backend: str = "pybullet"  # "analytic" too, to compare a policy across the two (sim-to-sim)
    paper: bool = False        # with held_out: also the paper trajectory
    paper_starts: int | None = None
    scenarios: tuple = ()
    scenario_starts: int = 4


def held_out_references(plan: EvalPlan) -> list[tuple[str, Any]]:
    """The plan's held-out references, the same for every policy and baseline evaluated with it."""
    from .trajectory import ReferenceFamily

    rng = np.random.default_rng([plan.seed_base, 0])  # apart from the starts' streams
    return [(f"held_out_{k}", ReferenceFamily().sample(rng, name=f"held_out_{k}")) for k in range(plan.held_out)]


def evaluate_policy(controller_factory, plan: EvalPlan, variant: str, seed: int, trajectory=None) -> list[dict[str, Any]]:
    """Episode rows of one trained policy: ``controller_factory(trajectory)`` gives its controller. The
    references: ``plan.held_out`` drawn ones (and the paper's with ``plan.paper``), else ``trajectory``
    (default: the paper's); then each of ``plan.scenarios`` on ``trajectory``."""
    from .evaluation.config import RobustnessSpec
    from .evaluation.metrics import metrics
    from .evaluation.robustness import scenario, scenario_wrappers
    from .runner import run_episode
    from .task import DEFAULT_START
    from .trajectory import PAPER_TRAJECTORY

    paper = trajectory or PAPER_TRAJECTORY
    name = getattr(paper, "name", "") or "custom"
    # The paper's trajectory is labelled as such; any other one by its name (not mistaken for the paper's).
    nominal = PAPER_EVALUATION if paper == PAPER_TRAJECTORY else f"trajectory_{name}"
    sets = []  # (evaluation, reference name, trajectory, wrappers, starts)
    if plan.held_out:
        sets += [(HELD_OUT_EVALUATION, ref, traj, None, plan.n_starts) for ref, traj in held_out_references(plan)]
    if not plan.held_out or plan.paper:
        sets.append((nominal, name, paper, None, plan.paper_starts or plan.n_starts))
    spec = RobustnessSpec(seeds=plan.scenario_starts, scenarios=tuple(plan.scenarios))
    for entry in plan.scenarios:
        sc = scenario(entry)
        sets.append((sc.name, name, paper, scenario_wrappers(sc, spec, paper), plan.scenario_starts))
    rows = []
    controllers: dict[int, Any] = {}
    for evaluation, ref_name, traj, wrappers, n_starts in sets:
        if id(traj) not in controllers:
            controllers = {id(traj): controller_factory(traj)}  # one at a time: an MPC holds its solver
        controller = controllers[id(traj)]
        for k in range(n_starts):
            log = run_episode(controller, traj, initial_state=DEFAULT_START, seed=plan.seed_base + k,
                              backend=plan.backend, wrappers=wrappers)
            m = metrics(log)
            hold = log.t >= (traj.times[-2] if len(traj.times) > 2 else 0.0)
            last = log.t >= log.t[-1] - 1.0 + 1e-9
            rows.append({"protocol": plan.protocol, "config": plan.config, "variant": variant, "seed": seed,
                         "episode": len(rows), "evaluation": evaluation, "reference": ref_name,
                         "rms_x_error": m["rms_x_error"], "final_x_error": m["final_x_error"],
                         "success": int(m["success"]), "fell": int(m["fell"]),
                         "energy": m["wheel_energy"], "smoothness": m["smoothness"],
                         "max_abs_theta_final_hold": float(np.max(np.abs(log.state[hold, 2]))) if hold.any() else math.nan,
                         "abs_theta_last_second": math.nan if log.fell else float(np.max(np.abs(log.state[last, 2]))),
                         "max_x_dot": m["max_x_dot"], "settle_time": m["settle_time"]})
    return rows


def _study_runs(study_dir: Path) -> tuple[list[dict[str, str]], list[str]]:
    """The study's finished runs (``variant``, ``seed``, ``run_dir``) and the names of those that are
    not (yet): each run's own ``run.json`` decides, not ``summary.csv``, which is written when a
    study invocation ends and can be stale (a run failed then and finished since, a study still running)."""
    from .study import DONE_STATUSES

    done, pending = [], []
    for meta in sorted(study_dir.glob("*/seed_*/run.json")):
        try:
            status = json.loads(meta.read_text()).get("status")
        except (OSError, ValueError):
            status = None
        name = f"{meta.parent.parent.name}/{meta.parent.name}"
        if status in DONE_STATUSES:
            done.append({"variant": meta.parent.parent.name, "seed": meta.parent.name[len("seed_"):],
                         "run_dir": str(meta.parent)})
        else:
            pending.append(name)
    return done, pending


def _typed(row: dict[str, str]) -> dict[str, Any]:
    """An episode row read back from CSV with the types :func:`evaluate_policy` gives it."""
    text, whole = ("protocol", "config", "variant", "evaluation", "reference"), ("seed", "episode", "success", "fell")
    return {key: row[key] if key in text else int(row[key]) if key in whole else float(row[key])
            for key in EPISODE_FIELDS}


#: Bumped when what an evaluation writes changes, so that older cached evaluations are not reused.
EVALUATION_VERSION = 2


def evaluate_study(study_dir: str | Path, plan: EvalPlan, which: str = "best_success") -> list[dict[str, Any]]:
    """Evaluate every finished run of an ``ewip study`` folder (each run's ``run.json`` says; the
    others are reported and left out, so a study can be evaluated while it runs).

    ``which`` model of each run is exported and evaluated (``best_success``, else ``final_model``
    when the run has none; or ``final_model``: the fixed budget's last). A variant named
    ``<name>_paper`` (the paper's hyperparameters) is reported as ``<name>`` with config ``paper``;
    every other variant with ``plan.config``, which therefore must not be ``paper``."""
    from .controllers import load_policy
    from .training.export import export_policy

    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise FileNotFoundError(f"study folder not found: {study_dir}")
    runs, pending = _study_runs(study_dir)
    if not runs:
        raise FileNotFoundError(f"no finished run in {study_dir}: is it an 'ewip study' output folder?")
    if pending:
        print(f"[stats] {study_dir}: not finished, left out: {', '.join(pending)}", file=sys.stderr)
    if plan.config == "paper" and any(not r["variant"].endswith("_paper") for r in runs):
        raise ValueError("--config paper would label the tuned runs as the paper's: the <name>_paper variants are "
                         "reported as config paper by themselves; use --config tuned")
    rows = []
    for r in runs:
        run_dir = Path(r["run_dir"])
        choice = which if (run_dir / which).exists() else "final_model"
        dest = run_dir / f"policy_{choice}"
        if not (dest / "policy.json").exists():
            export_policy(run_dir, dest, which=choice)
        variant, run_plan = r["variant"], plan
        if variant.endswith("_paper"):
            variant, run_plan = variant[: -len("_paper")], replace(plan, config="paper")
        # Each run's episodes are kept beside it, per plan, model and evaluation version, so that a rerun
        # (or a study evaluated while it runs) evaluates only what is new.
        stamp = [asdict(run_plan), choice, EVALUATION_VERSION, EPISODE_FIELDS,
                 hashlib.sha1((dest / "actor.safetensors").read_bytes()).hexdigest()]
        key = hashlib.sha1(json.dumps(stamp, sort_keys=True, default=str).encode()).hexdigest()[:10]
        cache = run_dir / f"evaluation_{key}.csv"
        mine = None
        if cache.is_file():
            with open(cache, newline="") as f:
                reader = csv.DictReader(f)
                if tuple(reader.fieldnames or ()) == EPISODE_FIELDS:
                    mine = [_typed(row) for row in reader]
        if mine is None:
            mine = evaluate_policy(lambda traj, d=dest: load_policy(d, trajectory=traj), run_plan, variant,
                                   int(r["seed"]))
            write_table(mine, cache, EPISODE_FIELDS)
        rows += mine
    return rows


def ship_median_seed(study_dir: str | Path, episodes: Sequence[dict[str, Any]], variant: str, dest: str | Path,
                     config: str = "tuned", evaluation: str | None = None, which: str = "best_success") -> int:
    """Copy the median seed's evaluated policy of ``variant`` (a study variant name: ``ppo_eh``,
    ``ppo_eh_paper``, …) from ``study_dir`` to ``dest`` (replacing it), and record in its ``policy.json``
    why it was picked: the seed ranking and the chosen seed's own numbers. Returns the seed."""
    import shutil

    name, cfg = (variant[: -len("_paper")], "paper") if variant.endswith("_paper") else (variant, config)
    mine = [r for r in episodes if r["variant"] == name and r["config"] == cfg]
    if not mine:
        raise ValueError(f"ship: no episodes of {name!r} ({cfg}) to pick a seed from")
    _, pending = _study_runs(Path(study_dir))
    unfinished = [p for p in pending if p.split("/")[0] == variant]
    if unfinished:
        raise ValueError(f"ship {variant}: runs not finished ({', '.join(unfinished)}): the median of the seeds "
                         "so far is not the study's")
    dest = Path(dest)
    if dest.exists() and not (dest / "policy.json").is_file():
        raise ValueError(f"ship: {dest} exists and is not a policy folder (no policy.json); not replacing it")
    evaluation = evaluation or ranking_evaluation(mine)
    ranking = seed_ranking(mine, evaluation)
    seed = median_seed(mine, evaluation)
    run_dir = Path(study_dir) / variant / f"seed_{seed}"
    choice = which if (run_dir / which).exists() else "final_model"
    source = run_dir / f"policy_{choice}"
    if not (source / "policy.json").is_file():
        raise FileNotFoundError(f"ship: {source} has no policy.json: evaluate the study first (ewip stats --evaluate)")
    if dest.exists():
        shutil.rmtree(dest)
    shutil.copytree(source, dest)
    meta = json.loads((dest / "policy.json").read_text())
    def summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
        return {"episodes": len(rows), "success_rate": float(np.mean([float(r["success"]) for r in rows])),
                "rms_x_error_median": float(np.median([float(r["rms_x_error"]) for r in rows])),
                "final_x_error_median": float(np.median([float(r["final_x_error"]) for r in rows])),
                "falls": int(sum(int(r["fell"]) for r in rows))}

    chosen = [r for r in mine if int(r["seed"]) == seed]
    meta["selection"] = {
        "rule": "the median seed of the study's evaluation (ranked by success rate, then median RMS x error)",
        "study": variant, "config": cfg, "evaluation": evaluation, "model": choice, "seed": seed,
        "ranking": [{"seed": s, "success_rate": sr, "rms_x_error_median": rms} for s, sr, rms in ranking],
        # the chosen seed's own numbers on each evaluation (starts: seeds seed_base + k of the plan)
        "results": {ev: summary([r for r in chosen if r["evaluation"] == ev])
                    for ev in sorted({r["evaluation"] for r in chosen})},
    }
    (dest / "policy.json").write_text(json.dumps(meta, indent=2) + "\n")
    return seed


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
