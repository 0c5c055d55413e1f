"""Benchmark: the single PyBullet EWIPEnv, the single analytic EWIPEnv and EWIPVectorEnv at
N = 64, 256, 1024, side by side in one run, on one thread.

Usage::

    python benchmarks/bench_vector_env.py            # print the table
    python benchmarks/bench_vector_env.py --write    # also write it into benchmarks/RESULTS.md

All variants run EWIP-EH-v0 (error_history 6) at a 0.01 s control period (10 physics steps of
1 ms), each in this one process with torch/OMP/BLAS threads set to 1 (the analytic step is
numpy elementwise work, single-threaded anyway). Two action variants:

- ``hold``: a constant action (zero wheel torque, link force ≈ the bob's weight); robots start
  from the env's start noise and fall or finish only now and then;
- ``small``: that action plus uniform noise of ±0.1 (normalised units) per step;
- ``random``: uniform random actions in [-1, 1] (drawn before the timed block); robots fall
  or, on the analytic backend, lose wheel grip (``model_invalid``) within a few steps, so resets are frequent: the single envs call ``reset()`` at each
  episode end, the vector env resets the finished rows inside ``step`` (``autoreset_mode``
  ``same_step``, what SB3 training uses). The share of robot-steps that ended an episode is
  reported.

``SB3VecEnv`` rows wrap the same vector env in the SB3 adapter (ewip_bullet/training/vec_env.py),
which also builds one info dict per robot per step, as the trainer runs it.

Timing: the variants take turns in blocks of about ``--block`` seconds each (so load from other
processes falls on all alike); a variant's rate is env steps (robots × vector steps) per
second of the median block over ``--rounds`` rounds. Resets are inside the blocks.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import datetime as _dt
import sys
import time
from pathlib import Path

import numpy as np

from _common import background_jobs, load_avg, machine, write_section
import ewip_bullet  # noqa: F401  (registers the ids)
from ewip_bullet import EWIPEnv
from ewip_bullet.envs.vector import EWIPVectorEnv

RESULTS = Path(__file__).with_name("RESULTS.md")
SECTION = "## Env: PyBullet vs batched analytic"
HOLD = np.array([0.0, 0.245], np.float32)  # zero torque, link force ≈ the bob's weight
SIZES = (64, 256, 1024)
CONTROL_DT = 0.01
KW = {"control_dt": CONTROL_DT, "error_history": 6}


MODES = ("hold", "small", "random")


def _actions(rng: np.random.Generator, mode: str, shape: tuple) -> np.ndarray:
    """The block's actions, drawn before it is timed."""
    if mode == "hold":
        return np.broadcast_to(HOLD, shape).astype(np.float32)
    if mode == "small":
        return np.clip(HOLD + rng.uniform(-0.1, 0.1, shape), -1, 1).astype(np.float32)
    return rng.uniform(-1, 1, shape).astype(np.float32)


def _single(backend: str, mode: str, seed: int):
    """A stepper over one EWIPEnv: run(k) does k steps, resetting at episode ends."""
    env = EWIPEnv(backend=backend, **KW)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    step, reset = env.step, env.reset
    count = {"steps": 0, "ends": 0}

    def run(k: int) -> float:
        acts = _actions(rng, mode, (k, 2))
        t0 = time.perf_counter()
        ends = 0
        for a in acts:
            _, _, term, trunc, _ = step(a)
            if term or trunc:
                reset()
                ends += 1
        dt = time.perf_counter() - t0
        count["steps"] += k
        count["ends"] += ends
        return dt

    return run, 1, env, count


def _vector(n: int, mode: str, seed: int, sb3: bool = False):
    """A stepper over EWIPVectorEnv(n) (optionally wrapped in SB3VecEnv): run(k) does k vector steps."""
    venv = EWIPVectorEnv(n, autoreset_mode="same_step", **KW)
    rng = np.random.default_rng(seed)
    count = {"steps": 0, "ends": 0}
    if sb3:
        from ewip_bullet.training.vec_env import SB3VecEnv

        wrapped = SB3VecEnv(venv)
        wrapped.seed(seed)
        wrapped.reset()

        def step(a):
            return wrapped.step(a)[2]
    else:
        venv.reset(seed=seed)

        def step(a):
            _, _, term, trunc, _ = venv.step(a)
            return term | trunc

    def run(k: int) -> float:
        acts = _actions(rng, mode, (k, n, 2))
        t0 = time.perf_counter()
        ends = 0
        for a in acts:
            ends += int(np.count_nonzero(step(a)))
        dt = time.perf_counter() - t0
        count["steps"] += k * n
        count["ends"] += ends
        return dt

    return run, n, venv, count


def run(rounds: int, block: float, sb3: bool) -> list[dict]:
    # Vector steps per block, from a rough rate guess so each block lasts about `block` seconds.
    specs = [("PyBullet EWIPEnv", lambda m, s: _single("pybullet", m, s), 4500.0),
             ("analytic EWIPEnv", lambda m, s: _single("analytic", m, s), 3000.0)]
    for n in SIZES:
        specs.append((f"EWIPVectorEnv N={n}", lambda m, s, n=n: _vector(n, m, s), 2000.0))
    if sb3:
        for n in SIZES:
            specs.append((f"SB3VecEnv(EWIPVectorEnv) N={n}", lambda m, s, n=n: _vector(n, m, s, sb3=True), 1000.0))
    rows = []
    for mode in MODES:
        variants = []
        for name, make, guess in specs:
            stepper, n, env, count = make(mode, 0)
            stepper(20)  # warm up (first steps build caches)
            count.update(steps=0, ends=0)
            # calibrate the block length on this variant
            k = max(5, int(guess * block))
            dt = stepper(k)
            k = max(5, int(k * block / max(dt, 1e-6)))
            count.update(steps=0, ends=0)
            variants.append({"name": name, "run": stepper, "n": n, "env": env, "count": count, "k": k, "rates": []})
        for _ in range(rounds):
            for v in variants:
                dt = v["run"](v["k"])
                v["rates"].append(v["k"] * v["n"] / dt)
        for v in variants:
            v["env"].close()
            c = v["count"]
            rows.append({"mode": mode, "name": v["name"], "n": v["n"], "rate": float(np.median(v["rates"])),
                         "min": float(np.min(v["rates"])), "max": float(np.max(v["rates"])),
                         "resets": c["ends"] / max(c["steps"], 1), "k": v["k"]})
    return rows


def table(rows: list[dict], rounds: int, block: float, load_before: str, load_after: str, jobs: list[str],
          cmd: str) -> str:
    ref = {m: next(r["rate"] for r in rows if r["mode"] == m and r["name"] == "PyBullet EWIPEnv")
           for m in MODES}
    lines = [
        SECTION, "",
        f"`{cmd}` ({_dt.date.today().isoformat()}). EWIP-EH-v0 at control_dt = {CONTROL_DT} s (10 physics steps "
        f"of 1 ms), one process, torch/OMP/BLAS threads 1; variants take turns in blocks of ≈{block:.2f} s, "
        f"rate = env steps (robots × vector steps) per second of the median of {rounds} blocks (min–max in brackets).",
        f"Machine: {machine('pybullet', 'numpy', 'gymnasium')}.",
        f"Load average (1/5/15 min): {load_before} before, {load_after} after."
        + (f" Running alongside: {'; '.join(jobs)}." if jobs else " No other training job running."),
        "",
        "| actions | env | robots | env steps/s | (min–max) | × single PyBullet | episode ends per env step |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(f"| {r['mode']} | {r['name']} | {r['n']} | {r['rate']:,.0f} | ({r['min']:,.0f}–{r['max']:,.0f}) "
                     f"| {r['rate'] / ref[r['mode']]:.1f}× | {r['resets']:.3f} |")
    worst = {}
    for m in MODES:
        r256 = next(r for r in rows if r["mode"] == m and r["name"] == "EWIPVectorEnv N=256")
        worst[m] = r256
    ok = all(w["rate"] >= 50_000 and w["rate"] / ref[m] >= 20 for m, w in worst.items())
    lines += [
        "",
        "Targets (EWIPVectorEnv at N = 256: ≥ 50,000 env steps/s and ≥ 20× the single PyBullet env of the same run): "
        + "; ".join(f"{m}: {w['rate']:,.0f} env steps/s, {w['rate'] / ref[m]:.0f}×" for m, w in worst.items())
        + (" — **met**." if ok else " — **not met**."),
        "",
        "*hold*: constant action (zero torque, link force ≈ the bob's weight); *small*: hold ± U(0.1) per step; *random*: uniform random actions in "
        "[-1, 1], so robots fall and reset often (the last column: episode ends per env step). The single envs reset with "
        "`env.reset()`; the vector env resets finished rows inside `step` (`autoreset_mode=\"same_step\"`). "
        "*SB3VecEnv* rows add the SB3 adapter (one info dict per robot per step, as training runs it).",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7, help="blocks per variant")
    ap.add_argument("--block", type=float, default=0.3, help="approximate seconds per block")
    ap.add_argument("--no-sb3", action="store_true", help="leave out the SB3VecEnv rows")
    ap.add_argument("--write", action="store_true", help="write the table into benchmarks/RESULTS.md")
    args = ap.parse_args()
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass
    load_before, jobs = load_avg(), background_jobs()
    rows = run(args.rounds, args.block, not args.no_sb3)
    cmd = "python benchmarks/bench_vector_env.py" + (" --write" if args.write else "") + \
        ("".join(f" {a}" for a in sys.argv[1:] if a != "--write"))
    text = table(rows, args.rounds, args.block, load_before, load_avg(), jobs, cmd)
    print(text)
    if args.write:
        write_section(text, SECTION, RESULTS)
        print(f"written to {RESULTS}")


if __name__ == "__main__":
    main()
