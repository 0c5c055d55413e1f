"""Evaluating trained runs and baselines into episode rows (PyBullet, several starts; cached per run)."""

from __future__ import annotations

import csv
import hashlib
import json
import math
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers import load_policy
from ..evaluation.config import build_controllers, load_eval_config
from ..evaluation.metrics import metrics
from ..evaluation.robustness import RobustnessSpec, scenario, scenario_wrappers
from ..experiments.study import DONE_STATUSES
from ..runner import run_episode
from ..task import DEFAULT_START
from ..training.export import export_policy
from ..trajectory import PAPER_TRAJECTORY, ReferenceFamily
from .tables import EPISODE_FIELDS, HELD_OUT_EVALUATION, PAPER_EVALUATION, write_table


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

    rng = np.random.default_rng([plan.seed_base, 0])  # apart from the starts' streams
    return [(f"held_out_{k}", ReferenceFamily().sample(rng, name=f"held_out_{k}")) for k in range(plan.held_out)]


def evaluate_policy(controller_factory, plan: EvalPlan, variant: str, seed: int, trajectory=None) -> list[dict[str, Any]]:
    """Episode rows of one trained policy: ``controller_factory(trajectory)`` gives its controller. The
    references: ``plan.held_out`` drawn ones (and the paper's with ``plan.paper``), else ``trajectory``
    (default: the paper's); then each of ``plan.scenarios`` on ``trajectory``."""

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


def study_runs(study_dir: Path) -> tuple[list[dict[str, str]], list[str]]:
    """The study's finished runs (``variant``, ``seed``, ``run_dir``) and the names of those that are
    not (yet): each run's own ``run.json`` decides, not ``summary.csv``, which is written when a
    study invocation ends and can be stale (a run failed then and finished since, a study still running)."""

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
    study_dir = Path(study_dir)
    if not study_dir.is_dir():
        raise FileNotFoundError(f"study folder not found: {study_dir}")
    runs, pending = study_runs(study_dir)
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


def evaluate_controllers(config_path: str | Path, plan: EvalPlan, policy_root: str | Path | None = None
                         ) -> list[dict[str, Any]]:
    """Episode rows of every controller of an evaluation config (e.g. the shipped policies, the MPC and
    the LQR of ``eval/paper.yaml``), each as one "seed" evaluated from ``plan.n_starts`` starts."""

    config = load_eval_config(config_path, policy_root=policy_root)
    rows = []
    for spec in config.controllers:
        one = type(config)(controllers=(spec,), trajectory=config.trajectory, physics_dt=config.physics_dt,
                           policy_root=config.policy_root)
        rows += evaluate_policy(lambda traj, c=one: build_controllers(c, traj)[0], plan, spec.name, 0,
                                trajectory=config.trajectory)
    return rows
