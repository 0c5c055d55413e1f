"""The tracking protocol's targets for a shipped policy, judged from episode tables."""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from .tables import HELD_OUT_EVALUATION, PAPER_EVALUATION

#: The tracking protocol's targets for a shipped policy (issue: "RL controllers that track any reference";
#: the smoothness target from "The paper at its own budgets, and RL trackers at the LQR's level").
TRACKING_TARGETS = (
    ("held-out success", ">=", 0.95),
    ("held-out median RMS x error / LQR's", "<=", 1.0),
    ("paper trajectory median RMS x error [m]", "<=", 0.05),
    ("worst robustness-scenario success", ">=", 0.90),
    ("final hold median |theta|, last second, runs that did not fall [rad]", "<=", 0.03),
    ("held-out median energy / MPC's", "<=", 3.0),
    ("held-out median smoothness (mean |dtau| per step) / LQR's", "<=", 1.0),
)


def tracking_targets(rows: Sequence[dict[str, Any]], variant: str, seed: int | None = None,
                     lqr: str = "LQR", mpc: str = "MPC (preview)", config: str = "tuned") -> list[dict[str, Any]]:
    """The tracking targets of one tracking-protocol variant (one ``seed``, or all its seeds), each with
    its value and whether it is met; the LQR and MPC rows (same held-out references and starts) are
    the baselines. Also reported, without a target: each scenario's success, the medians the ratios are
    made of, the whole final hold's max |θ| and the falls."""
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
        med(held, "smoothness") / med(lqr_held, "smoothness"),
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
