"""Seeds of a variant ranked, its median seed, and shipping that seed's policy."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .episodes import study_runs
from .tables import HELD_OUT_EVALUATION, PAPER_EVALUATION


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


def ship_median_seed(study_dir: str | Path, episodes: Sequence[dict[str, Any]], variant: str, dest: str | Path,
                     config: str = "tuned", evaluation: str | None = None, which: str = "best_success") -> int:
    """Copy the median seed's evaluated policy of ``variant`` (a study variant name: ``ppo_eh``,
    ``ppo_eh_paper``, …) from ``study_dir`` to ``dest`` (replacing it), and record in its ``policy.json``
    why it was picked: the seed ranking and the chosen seed's own numbers. Returns the seed."""

    name, cfg = (variant[: -len("_paper")], "paper") if variant.endswith("_paper") else (variant, config)
    mine = [r for r in episodes if r["variant"] == name and r["config"] == cfg]
    if not mine:
        raise ValueError(f"ship: no episodes of {name!r} ({cfg}) to pick a seed from")
    _, pending = study_runs(Path(study_dir))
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
