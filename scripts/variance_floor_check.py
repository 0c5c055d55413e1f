"""Why the shipped paper-protocol policies fail in MuJoCo (issue 32): their observation normalisers.

Each paper policy is judged from the same 8 perturbed starts (the paper protocol's evaluation) in PyBullet and
in MuJoCo twice: as shipped, and with its normaliser's variance floored at ``--floor`` (default 1e-4, a
standard deviation of 1 cm or 1 cm/s) at evaluation only. The weights are unchanged. In PyBullet the
policies' z and ż barely move (their training variance is ~1e-20), so the floor changes nothing there; if it
makes them succeed in MuJoCo, the unfloored normaliser is what failed them.

    python scripts/variance_floor_check.py --default-contact --out docs/data/sim_to_sim/variance_floor_default_contact.csv
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import statistics
from pathlib import Path

import numpy as np

from ewip_bullet.controllers import load_policy
from ewip_bullet.statistics.episodes import EvalPlan, evaluate_policy

POLICIES = ("ddpg", "ddpg_eh", "ppo", "ppo_eh")


def factory(name: str, floor: float | None):
    def make(trajectory):
        ctrl = load_policy(Path("policies") / name, trajectory=trajectory)
        norm = ctrl.policy.normalization
        if floor is not None and norm is not None:
            ctrl.policy.normalization = dataclasses.replace(norm, var=np.maximum(norm.var, floor))
        return ctrl
    return make


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--floor", type=float, default=1e-4)
    ap.add_argument("--starts", type=int, default=8)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--default-contact", action="store_true",
                    help="MuJoCo's default contact (solref 0.02 s, solimp 0.9-0.95 over 1 mm), as the sim-to-sim "
                         "table's 'before' (docs/results.md)")
    args = ap.parse_args()
    if args.default_contact:
        from ewip_bullet.robots.ewip import mujoco_sim

        mujoco_sim.CONTACT_TIMECONST, mujoco_sim.CONTACT_SOLIMP = 0.02, (0.9, 0.95, 0.001, 0.5, 2.0)
    rows = []
    for name in POLICIES:
        for engine in ("pybullet", "mujoco"):
            for floor in (None, args.floor):
                plan = EvalPlan("paper", "shipped", n_starts=args.starts, backend=engine)
                eps = evaluate_policy(factory(name, floor), plan, name, 0)
                success = statistics.mean(float(e["success"]) for e in eps)
                rms = statistics.median(float(e["rms_x_error"]) for e in eps)
                falls = sum(int(float(e["fell"])) for e in eps)
                row = {"policy": name, "engine": engine,
                       "contact": "pybullet" if engine == "pybullet" else ("default" if args.default_contact else "chosen"), "variance_floor": floor if floor is not None else "none",
                       "episodes": len(eps), "success": round(success, 3), "median_rms_x_error": round(rms, 4),
                       "falls": falls}
                rows.append(row)
                print(row, flush=True)
    if args.out:
        with open(args.out, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)


if __name__ == "__main__":
    main()
