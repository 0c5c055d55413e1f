"""The results of ``ewip tune``: ``DIR/summary.csv`` (one row per variant), one figure per variant (the best
judged score against trials, and the settings' importances), the page of both, each variant's best trial as
an ordinary training config (``--write-best``) and the plan (``--dry-run``)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import yaml

from ..statistics.tables import write_table
from .space import TuneError, trial_config
from .study import display_path
from .trials import ENDED, read_trials
from .tune_spec import Tune, Variant

__all__ = ["SUMMARY_FIELDS", "summary_rows", "best_config", "write_best", "write_report", "importances",
           "tuning_figure", "print_plan"]

SUMMARY_FIELDS = ("variant", "algorithm", "budget", "trials", "complete", "pruned", "error", "running",
                  "env_steps", "step_allowance", "minutes", "best_trial", "best_score", "best_success",
                  "best_rms_x_error", "saturate_cost", "best_settings")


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
                  f"({display_path(tune.path)}), trial {best['trial']}:\n# score {best['score']:.4f} (success "
                  f"{best['success']:.2f}, mean RMS x error {best['rms_x_error']:.4f} m over {tune.spec.judge.starts} "
                  f"PyBullet starts).\n# A variant of {display_path(v.config_path)}; searched: "
                  f"{', '.join(d.key for d in v.dims)}.\n")
        path.write_text(header + yaml.safe_dump(config, sort_keys=False))
        written.append(path)
    return written


def write_report(tune: Tune) -> tuple[Path, list[Path], Path]:
    """``DIR/summary.csv``, one figure per variant (``DIR/<variant>.png``): the best judged score against
    trials, and the settings' importances (Optuna's PED-ANOVA) over the trials that ended; and the page of
    both with the winning settings, ``DIR/index.html``."""
    from ..pages import write_tune_page   # the pages load OpenCV (cv2): only a report needs them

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
    import optuna   # optuna: loaded only where it is used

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
    import matplotlib   # matplotlib: ~1 s, only a figure needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt   # matplotlib: ~1 s, only a figure needs it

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
              f"({', '.join(d.key for d in v.dims)})  {ended} ended  -> {display_path(v.folder)}")
