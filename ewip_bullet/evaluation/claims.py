"""The paper's claims, one by one, each with the numbers that decide it and a verdict.

Inputs, all small committed files (so the table regenerates without re-running anything):

- an episode table of ``ewip stats --evaluate-config eval/paper.yaml`` (every controller from
  the env's start distribution: the RL figures as statistics, never one rollout);
- ``torque_map_similarity.csv`` of ``ewip eval`` (Figs. 10–11 against the MPC as the paper ran it);
- ``first_success.csv``: the training cost of each shipped variant (``docs/training.md``).

RL numbers are IQMs with 95 % stratified bootstrap CIs over seeds × starts, and
probabilities of improvement (rliable). Where each variant has only one trained seed, a claim
about the algorithm cannot be settled: such rows say so, and their verdict describes the
shipped policies only.

Verdicts: **reproduced**, **refuted**, **partly**, **inconclusive**.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..experiments.study import DONE_STATUSES
from ..records.csvtable import read_table
from ..statistics import interval_estimate, probability_of_improvement, score_matrix
from .metrics import markdown_cell

__all__ = ["claims_table", "write_claims", "evidence_basis", "read_csv"]

RL = ("DDPG", "DDPG-EH", "PPO", "PPO-EH")
#: A study's variant names (train/studies/paper_protocol.yaml) for the RL variants of the claims.
STUDY_NAMES = {"ddpg": "DDPG", "ddpg_eh": "DDPG-EH", "ppo": "PPO", "ppo_eh": "PPO-EH"}
MPC_PAPER, MPC_PREVIEW, LQR = "MPC (paper)", "MPC (preview)", "LQR"


def read_csv(path: Path) -> list[dict[str, str]]:
    """A committed table's rows, read strictly (:func:`ewip_bullet.records.csvtable.read_table`)."""
    return [row for _, row in read_table(path)[1]]


class Evidence:
    """The inputs, with helpers that format a statistic for the table."""

    def __init__(self, episodes: Sequence[dict[str, str]], similarity: Sequence[dict[str, str]],
                 first_success: Sequence[dict[str, str]], reps: int = 2000):
        self.reps = reps
        self.by_variant: dict[str, list[dict[str, str]]] = {}
        for r in episodes:
            self.by_variant.setdefault(r["variant"], []).append(r)
        self.similarity = list(similarity)
        self.first = {r["variant"]: r for r in first_success}
        self.n_seeds = {v: len({r["seed"] for r in rows}) for v, rows in self.by_variant.items()}
        self.n_starts = {v: len(rows) // max(self.n_seeds[v], 1) for v, rows in self.by_variant.items()}
        self._cache: dict[tuple, tuple[float, float, float]] = {}  # each bootstrap once: they cost ~0.1 s

    def m(self, variant: str, metric: str) -> np.ndarray:
        if variant not in self.by_variant:
            raise ValueError(f"no episodes of {variant!r} (have {sorted(self.by_variant)})")
        return score_matrix(self.by_variant[variant], metric)

    def iqm(self, variant: str, metric: str) -> tuple[float, float, float]:
        key = ("iqm", variant, metric)
        if key not in self._cache:
            self._cache[key] = interval_estimate(self.m(variant, metric), self.reps,
                                                 aggregate="mean" if metric == "success_rate" else "iqm")
        return self._cache[key]

    def _poi(self, better: str, worse: str, metric: str) -> tuple[float, float, float]:
        key = ("poi", better, worse, metric)
        if key not in self._cache:
            self._cache[key] = probability_of_improvement(self.m(better, metric), self.m(worse, metric),
                                                          higher_is_better=metric == "success_rate", reps=self.reps)
        return self._cache[key]

    def fmt(self, variant: str, metric: str, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
        v, lo, hi = self.iqm(variant, metric)
        f = f"{{:.{digits}g}}"
        return f"{variant} {f.format(v * scale)}{unit} [{f.format(lo * scale)}, {f.format(hi * scale)}]"

    def poi(self, better: str, worse: str, metric: str) -> float:
        return self._poi(better, worse, metric)[0]

    def fmt_poi(self, better: str, worse: str, metric: str) -> str:
        p, lo, hi = self._poi(better, worse, metric)
        return f"P({better} better than {worse} on {metric}) = {p:.2f} [{lo:.2f}, {hi:.2f}]"

    def one_seed(self, variants: Sequence[str]) -> bool:
        return any(self.n_seeds.get(v, 0) < 2 for v in variants)


def evidence_basis(ev: Evidence, variants: Sequence[str]) -> str:
    return ", ".join(f"{v}: {ev.n_seeds.get(v, 0)} seed{'s' if ev.n_seeds.get(v, 0) != 1 else ''} × "
                     f"{ev.n_starts.get(v, 0)} starts" for v in variants)


def _rl_verdict(ev: Evidence, holds: bool, partly: bool, variants: Sequence[str]) -> str:
    verdict = "reproduced" if holds else ("partly" if partly else "refuted")
    if ev.one_seed(variants):
        return f"{verdict} for the shipped policies; inconclusive for the algorithms (one seed each)"
    few = min(ev.n_seeds.get(v, 0) for v in variants)
    return verdict if few >= 5 else f"{verdict} (over {few} seeds: tentative)"


def _eh_helps(e: Evidence):
    pd, pp = e.poi("DDPG-EH", "DDPG", "rms_x_error"), e.poi("PPO-EH", "PPO", "rms_x_error")
    nums = "; ".join([e.fmt("DDPG-EH", "rms_x_error", " m"), e.fmt("DDPG", "rms_x_error", " m"),
                      e.fmt("PPO-EH", "rms_x_error", " m"), e.fmt("PPO", "rms_x_error", " m"),
                      e.fmt_poi("DDPG-EH", "DDPG", "rms_x_error"), e.fmt_poi("PPO-EH", "PPO", "rms_x_error")])
    return nums, _rl_verdict(e, pd > 0.75 and pp > 0.75, pd > 0.75 or pp > 0.75, RL)


def _steps(r: dict) -> float:  # an empty entry: no success within the budget
    return float(r["env_steps"]) if r["env_steps"] not in ("", "never") else float("inf")


def _eh_faster(e: Evidence):
    rows = [e.first[v] for v in RL if v in e.first]
    nums = "; ".join(f"{r['variant']}: first success at "
                     f"{f'{int(_steps(r)):,} steps' if _steps(r) < float('inf') else 'none within the budget'} "
                     f"({r['reward']}{', ' + r['note'] if r.get('note') else ''})" for r in rows)
    same = len({r["reward"] for r in rows}) == 1

    def quicker(a: dict, b: dict) -> bool:
        # the median first success; when neither's median is reached, more seeds that succeeded at all
        if _steps(a) == _steps(b) == float("inf") and a.get("successes") and b.get("successes"):
            return int(a["successes"]) > int(b["successes"])
        return _steps(a) < _steps(b)

    def never(r: dict) -> bool:  # no seed of the variant succeeded at all within the budget
        return _steps(r) == float("inf") and str(r.get("successes", "")) in ("0", "")

    pairs = [(e.first[a], e.first[b]) for a, b in (("DDPG-EH", "DDPG"), ("PPO-EH", "PPO"))]
    if all(never(a) and never(b) for a, b in pairs):
        return nums, "inconclusive: no run of any variant succeeded within the budget"
    pairs = [quicker(a, b) for a, b in pairs]
    faster, some = all(pairs), any(pairs)
    if not same:
        return nums + " — the variants without EH trained on other rewards", "inconclusive (confounded, one seed)"
    return nums, _rl_verdict(e, faster, some, RL)


def _ddpg_follows_best(e: Evidence):
    best = min(RL, key=lambda v: e.iqm(v, "rms_x_error")[0])
    nums = "; ".join(e.fmt(v, "rms_x_error", " m") for v in RL) + f"; lowest IQM: {best}"
    if not best.startswith("DDPG"):
        return nums, _rl_verdict(e, False, False, RL)
    pois = [e.poi(best, v, "rms_x_error") for v in ("PPO", "PPO-EH")]
    nums += "; " + "; ".join(e.fmt_poi(best, v, "rms_x_error") for v in ("PPO", "PPO-EH"))
    return nums, _rl_verdict(e, min(pois) > 0.75, True, RL)


def _ddpg_eh_best(e: Evidence):
    others = [v for v in RL if v != "DDPG-EH"]
    pois = [e.poi("DDPG-EH", v, "rms_x_error") for v in others]
    nums = "; ".join(e.fmt_poi("DDPG-EH", v, "rms_x_error") for v in others) + "; " + "; ".join(
        e.fmt(v, "success_rate") for v in RL)
    return nums, _rl_verdict(e, min(pois) > 0.75, max(pois) > 0.75, RL)


def _ddpg_stops_worse(e: Evidence):
    p = e.poi("DDPG-EH", "DDPG", "final_x_error")
    nums = "; ".join([e.fmt("DDPG", "final_x_error", " m"), e.fmt("DDPG-EH", "final_x_error", " m"),
                      e.fmt_poi("DDPG-EH", "DDPG", "final_x_error")])
    return nums, _rl_verdict(e, p > 0.75, p > 0.6, ("DDPG", "DDPG-EH"))


def _ppo_struggles_to_stop(e: Evidence):
    ppo = [e.iqm(v, "final_x_error")[0] for v in ("PPO", "PPO-EH")]
    ddpg = [e.iqm(v, "final_x_error")[0] for v in ("DDPG", "DDPG-EH")]
    mpc = e.iqm(MPC_PAPER, "final_x_error")[0]
    nums = "; ".join([e.fmt(v, "final_x_error", " m") for v in RL] + [f"MPC (paper) {mpc:.2g} m"])
    return nums, _rl_verdict(e, min(ppo) > max(ddpg), max(ppo) > min(ddpg), RL)


def _ppo_noisy(e: Evidence):
    nums = "; ".join(e.fmt(v, "smoothness", " N·m", digits=2) for v in (*RL, MPC_PAPER, LQR)) + \
        " (mean |Δτ| per control step)"
    ppo = min(e.iqm(v, "smoothness")[0] for v in ("PPO", "PPO-EH"))
    ddpg = max(e.iqm(v, "smoothness")[0] for v in ("DDPG", "DDPG-EH"))
    mpc = e.iqm(MPC_PAPER, "smoothness")[0]
    return nums, _rl_verdict(e, ppo > ddpg and ppo > mpc, ppo > mpc, RL)


def _ppo_most_energy(e: Evidence):
    energy = {v: e.iqm(v, "energy")[0] for v in (*RL, MPC_PAPER)}
    top = max(energy, key=energy.get)
    nums = "; ".join(e.fmt(v, "energy", " J") for v in (*RL, MPC_PAPER)) + f"; most: {top}"
    return nums, _rl_verdict(e, top.startswith("PPO"), False, RL)


def _mpc_falls_behind(e: Evidence):
    nums = "; ".join([e.fmt(MPC_PAPER, "rms_x_error", " m"), e.fmt(MPC_PREVIEW, "rms_x_error", " m")] +
                     [e.fmt(v, "rms_x_error", " m") for v in RL])
    behind = e.iqm(MPC_PAPER, "rms_x_error")[0]
    ahead = [v for v in RL if e.iqm(v, "rms_x_error")[0] < behind]
    nums += f"; RL variants tracking better than the MPC without preview: {', '.join(ahead) or 'none'}"
    lags = behind > 3 * e.iqm(MPC_PREVIEW, "rms_x_error")[0]
    if lags and ahead:
        return nums, _rl_verdict(e, True, False, ahead)
    return nums, ("partly: the MPC without preview lags, but no RL variant follows better" if lags
                  else "refuted: the MPC without preview does not lag")


def _ddpg_less_power(e: Evidence):
    mpc = e.iqm(MPC_PAPER, "energy")[0]
    less = [v for v in ("DDPG", "DDPG-EH") if e.iqm(v, "energy")[0] < mpc]
    nums = "; ".join(e.fmt(v, "energy", " J") for v in ("DDPG", "DDPG-EH", MPC_PAPER, MPC_PREVIEW)) + \
        " (∫|τ φ̇| dt)"
    return nums, _rl_verdict(e, len(less) == 2, len(less) == 1, ("DDPG", "DDPG-EH"))


def _peak_half(e: Evidence):
    names = (MPC_PAPER, MPC_PREVIEW, LQR, *RL)
    peaks = {v: e.iqm(v, "max_x_dot")[0] for v in names}
    nums = "; ".join(f"{v} {p:.2f} m/s" for v, p in peaks.items()) + " (IQM of max |ẋ|)"
    near = [v for v, p in peaks.items() if abs(p - 0.5) <= 0.1]
    return nums, "reproduced" if len(near) == len(names) else ("partly" if near else "refuted")


def _torque_map(e: Evidence):
    rows = [r for r in e.similarity if r["controller"] == "DDPG-EH"]
    if not rows:
        return "no DDPG-EH torque map in the similarity table", "inconclusive"
    nums = "; ".join(f"Fig. {r['figure']}: correlation {float(r['correlation']):.2f}, RMS difference "
                     f"{float(r['rms_difference']):.3f} N·m against {r['reference']}" for r in rows)
    corr = min(float(r["correlation"]) for r in rows)
    return nums, "reproduced" if corr > 0.9 else ("partly" if corr > 0.5 else "refuted")


#: The claims in the paper's order, each with the function that gives its numbers and verdict.
CLAIMS: list[tuple[str, Callable[[Evidence], tuple[str, str]]]] = [
    ("EH helps both algorithms (lower tracking error)", _eh_helps),
    ("EH variants learn faster", _eh_faster),
    ("DDPG follows the trajectory best (among the RL controllers)", _ddpg_follows_best),
    ("DDPG-EH is the best RL controller", _ddpg_eh_best),
    ("DDPG without EH stops worse", _ddpg_stops_worse),
    ("PPO struggles to stop", _ppo_struggles_to_stop),
    ("PPO's control is noisy", _ppo_noisy),
    ("PPO pumps the most energy into the wheel", _ppo_most_energy),
    ("The MPC falls behind (RL follows the waypoints)", _mpc_falls_behind),
    ("DDPG uses less wheel power than the MPC", _ddpg_less_power),
    ("Every controller peaks at 0.5 m/s", _peak_half),
    ("DDPG-EH's torque map has closely converged to the MPC's", _torque_map),
]


def claims_table(ev: Evidence) -> list[dict[str, str]]:
    """One row per claim: ``claim``, ``numbers``, ``verdict``."""
    rows = []
    for claim, decide in CLAIMS:
        numbers, verdict = decide(ev)
        rows.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    return rows


def write_claims(rows: Sequence[dict[str, str]], out: Path, basis: str) -> str:
    """Write ``out``'s .csv and .md, each through a temporary file and a rename (a crash leaves the old whole)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["claim", "numbers", "verdict"])
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out.with_suffix(".csv"))
    lines = [f"Basis: {basis}. RL numbers: IQM [95 % CI].", "", "| claim | numbers | verdict |", "|---|---|---|"]
    lines += ["| " + " | ".join(markdown_cell(r[k]) for k in ("claim", "numbers", "verdict")) + " |" for r in rows]
    text = "\n".join(lines) + "\n"
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, out.with_suffix(".md"))
    return text


def first_success_from_summary(summary: Sequence[dict[str, str]], suffix: str = "") -> list[dict[str, str]]:
    """first_success rows from an ``ewip study`` summary: per variant (``ddpg`` … ``ppo_eh`` + ``suffix``),
    the median over seeds of the env steps to the first successful evaluation, a run without one counting
    as never (so the median is "none" when fewer than half succeeded)."""
    out = []
    for key, name in STUDY_NAMES.items():
        runs = [r for r in summary if r["variant"] == key + suffix and r.get("status") in DONE_STATUSES]
        if not runs:
            continue
        steps = sorted(float(r["first_success_steps"]) if r["first_success_steps"] not in ("", "None") else math.inf
                       for r in runs)
        med = steps[(len(steps) - 1) // 2]
        ok = sum(1 for v in steps if v < math.inf)
        out.append({"variant": name, "config": runs[0]["config"], "reward": "default",
                    "env_steps": "" if med == math.inf else str(int(med)), "episodes": "",
                    "minutes": f"{np.median([float(r['minutes']) for r in runs]):.1f}",
                    "note": f"median over {len(runs)} seeds; {ok} of {len(runs)} succeeded within the budget",
                    "successes": str(ok), "seeds": str(len(runs))})
    return out
