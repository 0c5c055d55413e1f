"""``ewip stats``: statistics over seeds (IQM, 95 % CIs) from episode tables."""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

from ..evaluation.robustness import scenario

from ..limits import MAX_BOOTSTRAP_REPS
from ..pages import write_stats_page
from ..statistics import (
    EPISODE_FIELDS,
    HELD_OUT_EVALUATION,
    IMPROVEMENT_FIELDS,
    METRICS,
    STAT_FIELDS,
    TARGET_FIELDS,
    EvalPlan,
    evaluate_controllers,
    evaluate_study,
    improvement_table,
    median_seed,
    plot_statistics,
    ranking_evaluation,
    read_episodes,
    seed_ranking,
    ship_median_seed,
    statistics_table,
    tracking_targets,
    write_table,
)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ewip stats", description=(
        "Statistics over seeds (IQM, 95 % stratified bootstrap CI) from episode tables; with --evaluate, "
        "first evaluate a study's runs into an episode table."))
    p.add_argument("episodes", nargs="+", help="episode CSV tables (docs/data/*_episodes.csv)")
    p.add_argument("--evaluate", metavar="STUDY_DIR", default=None,
                   help="evaluate this study's runs first and write the (single) episode table given")
    p.add_argument("--evaluate-config", metavar="EVAL_YAML", default=None,
                   help="evaluate every controller of an eval config (one seed each) into the episode table given")
    p.add_argument("--protocol", choices=("paper", "paper_budget", "tracking", "ablation", "shipped"), default="paper",
                   help="the rows' protocol label (paper_budget: the paper protocol at the paper's budgets)")
    p.add_argument("--config", choices=("tuned", "paper", "shipped", "baseline"), default="tuned",
                   help="the config column: tuned or paper hyperparameters; shipped policies; baseline (MPC, LQR)")
    p.add_argument("--starts", type=int, default=8, help="evaluation starts per reference")
    p.add_argument("--held-out", type=int, default=0, help="held-out references (tracking protocol)")
    p.add_argument("--paper", action="store_true", help="with --held-out: also evaluate on the paper trajectory")
    p.add_argument("--paper-starts", type=int, default=None, help="starts on the paper trajectory (default --starts)")
    p.add_argument("--scenarios", nargs="*", default=(), metavar="SCENARIO",
                   help="also evaluate under these robustness scenarios (push, noise, bob_mass-20%%, ...), on the "
                        "paper trajectory")
    p.add_argument("--scenario-starts", type=int, default=4, help="starts per robustness scenario")
    p.add_argument("--which", choices=("best_success", "final_model"), default="best_success",
                   help="--evaluate: the model of each run (best_success falls back to final_model)")
    p.add_argument("--out", default="docs/data/rl_statistics.csv")
    p.add_argument("--figure", default="docs/img/rl_statistics.png")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--ship", nargs="*", default=(), metavar="VARIANT=DEST",
                   help="with --evaluate: copy each VARIANT's median seed to DEST (e.g. ppo_eh=policies/ppo_eh)")
    p.add_argument("--targets", default=None, metavar="CSV",
                   help="also write the tracking targets of every tracking-protocol variant (all seeds and its "
                        "median seed; needs LQR and MPC (preview) held-out episodes) to this CSV")
    p.add_argument("--improvement", default=None, metavar="CSV",
                   help="also write P(improvement) with its 95 %% CI of every variant against each --over variant "
                        "(same protocol, config and evaluation) to this CSV")
    p.add_argument("--over", nargs="+", default=(), metavar="BASE",
                   help="the base variants of --improvement (e.g. ppo_base ddpg_base)")
    p.add_argument("--figure-protocols", nargs="+", default=None, metavar="PROTOCOL",
                   help="draw only these protocols' rows in --figure (default: every row)")
    p.add_argument("--figure-metrics", nargs="+", default=None, metavar="METRIC",
                   help=f"the metrics of --figure (default rms_x_error final_x_error success_rate energy; any of "
                        f"{' '.join(METRICS)})")
    p.add_argument("--page", default=None, metavar="HTML",
                   help="also write a page of the results (the figure, the table, P(improvement)) to this .html file")
    p.add_argument("--force", action="store_true",
                   help="replace existing output files (--out, --figure, --targets, --improvement, --page, the --evaluate episode table)")
    return p


def _check_options(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """The options that contradict each other or the limits (argparse's error and exit)."""
    if args.reps > MAX_BOOTSTRAP_REPS:
        p.error(f"--reps {args.reps} is over the limit of {MAX_BOOTSTRAP_REPS} bootstrap replications")
    bad = [m for m in args.figure_metrics or () if m not in METRICS]
    if bad:
        p.error(f"--figure-metrics: unknown metric(s) {' '.join(bad)}; choose from {' '.join(METRICS)}")
    if bool(args.improvement) != bool(args.over):
        p.error("--improvement and --over go together: the CSV to write and the base variants to compare against")
    if args.page is not None and Path(args.page).suffix.lower() != ".html":
        p.error(f"--page must name an .html file, got {args.page}")


def _check_counts(p: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.starts < 1 or args.held_out < 0 or args.reps < 100 or args.scenario_starts < 1:
        p.error("--starts and --scenario-starts must be >= 1, --held-out >= 0 and --reps >= 100")
    if (args.evaluate or args.evaluate_config) and (len(args.episodes) != 1 or (args.evaluate and args.evaluate_config)):
        p.error("--evaluate / --evaluate-config write one episode table: give exactly one path, and only one of them")


def _files_problem(args: argparse.Namespace) -> str:
    """What forbids the run, before any work (empty: nothing): an unreadable input table, an output that is also
    an input (or written twice), a folder that cannot be written, an output that exists without --force."""
    evaluating = bool(args.evaluate or args.evaluate_config)
    extra = [o for o in (args.targets, args.improvement, args.page) if o]
    outputs = [args.out, args.figure] + extra + ([args.episodes[0]] if evaluating and args.episodes else [])
    if not evaluating:  # the inputs first: a bad table is the error to name
        try:
            read_episodes(args.episodes)
        except (FileNotFoundError, ValueError) as err:
            return str(err)
    inputs = {Path(e).resolve() for e in args.episodes} if not evaluating else set()
    written = [Path(o).resolve() for o in [args.out, args.figure] + extra]
    clash = [str(o) for o in written if o in inputs or written.count(o) > 1]
    if clash:
        return (f"{', '.join(sorted(set(clash)))} would be both read and written (or written twice); "
                "give the outputs paths of their own")
    for o in outputs:  # every output's folder, before any work: a run never stops half-written
        folder = Path(o).resolve().parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            ok = os.access(folder, os.W_OK)
        except OSError:
            ok = False
        if not ok:
            return f"cannot write {o} (its folder {folder} cannot be made or written)"
    existing = [o for o in outputs if Path(o).exists()]
    if existing and not args.force:
        return (f"would replace {', '.join(existing)}; pass --force to regenerate them "
                "(the defaults are the committed docs/data files)")
    return ""


def _evaluate(args: argparse.Namespace) -> None:
    """--evaluate (and --ship) or --evaluate-config: write the episode table the statistics read."""
    for entry in args.scenarios:
        scenario(entry)  # an unknown name fails here, before any evaluation runs
    if args.paper_starts is not None and args.paper_starts < 1:
        raise ValueError("--paper-starts must be >= 1")
    plan = EvalPlan(args.protocol, args.config, args.starts, args.held_out, paper=args.paper,
                    paper_starts=args.paper_starts,
                    scenarios=tuple(args.scenarios), scenario_starts=args.scenario_starts)
    if args.evaluate is not None:
        rows = evaluate_study(args.evaluate, plan, which=args.which)
        write_table(rows, Path(args.episodes[0]), EPISODE_FIELDS)
        print(f"[stats] {len(rows)} episodes -> {args.episodes[0]}")
        for item in args.ship:
            variant, sep, dest = item.partition("=")
            if not sep or not variant or not dest:
                raise ValueError(f"--ship takes VARIANT=DEST, got {item!r}")
            seed = ship_median_seed(args.evaluate, rows, variant, dest, config=args.config, which=args.which)
            print(f"[stats] shipped {variant} seed {seed} -> {dest}")
    elif args.ship:
        raise ValueError("--ship needs --evaluate (the study whose median seeds are shipped)")
    if args.evaluate_config is not None:
        rows = evaluate_controllers(args.evaluate_config, plan)
        write_table(rows, Path(args.episodes[0]), EPISODE_FIELDS)
        print(f"[stats] {len(rows)} episodes -> {args.episodes[0]}")


@dataclass
class _Tables:
    """What one run computes from the episode tables."""

    episodes: list[dict]
    stats: list[dict]
    improvement: list[dict] = field(default_factory=list)
    drawn: list[dict] = field(default_factory=list)   # the rows of --figure
    targets: list[dict] = field(default_factory=list)


def _tables(args: argparse.Namespace) -> _Tables:
    episodes = read_episodes(args.episodes)
    stats = statistics_table(episodes, reps=args.reps)
    tables = _Tables(episodes, stats, drawn=stats)
    if args.over:
        tables.improvement = improvement_table(episodes, args.over, reps=args.reps)
    if args.figure_protocols:
        tables.drawn = [r for r in stats if r["protocol"] in args.figure_protocols]
        if not tables.drawn:
            raise ValueError(f"--figure-protocols {' '.join(args.figure_protocols)}: no rows of these "
                             f"protocols (the tables have {', '.join(sorted({r['protocol'] for r in stats}))})")
    if args.targets is not None:
        for variant, config in sorted({(r["variant"], r["config"]) for r in episodes
                                       if r["protocol"] == "tracking" and r["config"] not in ("baseline", "shipped")}):
            mine = [r for r in episodes if (r["variant"], r["config"], r["protocol"]) == (variant, config, "tracking")]
            tables.targets += tracking_targets(episodes, variant, config=config)
            tables.targets += tracking_targets(episodes, variant, median_seed(mine, HELD_OUT_EVALUATION), config=config)
    return tables


def _write(args: argparse.Namespace, tables: _Tables) -> None:
    """Write the outputs and print what they hold."""
    stats, improvement, episodes = tables.stats, tables.improvement, tables.episodes
    write_table(stats, Path(args.out), STAT_FIELDS)
    plot_statistics(tables.drawn, Path(args.figure), **({"metrics": args.figure_metrics} if args.figure_metrics else {}))
    if args.improvement:
        write_table(improvement, Path(args.improvement), IMPROVEMENT_FIELDS)
        for r in improvement:
            print(f"[improvement] {r['protocol']} {r['variant']} over {r['base']} ({r['evaluation']}, {r['metric']}): "
                  f"P = {r['probability']:.2f} [{r['ci_low']:.2f}, {r['ci_high']:.2f}]")
    for r in stats:
        print(f"{r['protocol']:8s} {r['config']:6s} {r['variant']:18s} {r['evaluation']:16s} {r['metric']:14s} "
              f"n={r['n_seeds']:2d} "
              f"IQM {r['iqm']:.4g} [{r['ci_low']:.4g}, {r['ci_high']:.4g}]")
    for variant in sorted({(r["protocol"], r["config"], r["variant"]) for r in episodes
                           if r["config"] not in ("baseline", "shipped")}):
        mine = [r for r in episodes if (r["protocol"], r["config"], r["variant"]) == variant]
        if len({r["seed"] for r in mine}) > 1:
            ev = ranking_evaluation(mine)
            ranking = ", ".join(f"{sd} ({sr:.0%}, {rms:.3f} m)" for sd, sr, rms in seed_ranking(mine, ev))
            print(f"[stats] {' '.join(variant)}: median seed {median_seed(mine, ev)} on {ev}; seeds best first "
                  f"(success, median RMS): {ranking}")
    if args.targets is not None:
        write_table(tables.targets, Path(args.targets), TARGET_FIELDS)
        for t in tables.targets:
            print(f"[targets] {t['variant']} seed {t['seed']}: {t['target']} = {t['value']:.4g} {t['goal']}"
                  + ("" if t["met"] == "" else (" met" if t["met"] else " NOT met")))
    print(f"[stats] {args.out}, {args.figure}")
    if args.page is not None:
        print(f"[stats] page: {write_stats_page(args.page, stats, improvement, args.figure, args.episodes)}")


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    _check_options(p, args)
    problem = _files_problem(args)
    if problem:
        print(f"ewip stats: {problem}", file=sys.stderr)
        return 2
    _check_counts(p, args)
    try:
        _evaluate(args)
        tables = _tables(args)
    except (FileNotFoundError, ValueError) as err:
        print(f"ewip stats: {err}", file=sys.stderr)
        return 2
    _write(args, tables)
    return 0
