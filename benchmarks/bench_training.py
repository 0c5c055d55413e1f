"""Benchmark: PPO-EH training end to end, PyBullet (ppo_eh_tuned) vs the batched analytic
backend (ppo_eh_analytic), and where the analytic run's time goes.

Usage::

    python benchmarks/bench_training.py                    # both configs + the analytic sweep
    python benchmarks/bench_training.py --steps 200000 --write
    python benchmarks/bench_training.py --no-sweep         # only the two end-to-end runs

Each run is ``ewip_bullet.training.trainer.train`` (what ``ewip train`` runs) on a copy of the
shipped config written to a temporary folder, with ``--total-timesteps``-style budget
``--steps`` (SB3 rounds it up to whole rollouts), ``stop_on_success: false``,
``checkpoint_freq`` past the budget and ``eval_freq`` = ``--eval-freq`` (the evaluations on the
paper trajectory in PyBullet are timed and reported apart). The shipped configs are not changed.

Timers wrap, at class level, for the duration of a run:

- ``OnPolicyAlgorithm.collect_rollouts`` (rollout collection), and inside it
  ``VecNormalize.step_wait`` (the whole env stack: normalisation, VecMonitor, the SB3 adapter
  or DummyVecEnv, the env) and ``DummyVecEnv.step_wait`` / ``EWIPVectorEnv.step`` (the envs
  alone), ``CallbackList.on_step`` (the trainer's callbacks; evaluation is subtracted from it);
  the rest of collect_rollouts is the policy forward pass, action clipping and the buffer;
- ``PPO.train`` (the gradient updates);
- ``Run._evaluate`` (evaluation) and ``SB3Learner.save_checkpoint``.

*env steps/s end to end* = num_timesteps / the whole ``train()`` call (env and model set-up,
learning, saving), evaluation time excluded (and given beside it).

The sweep re-runs the analytic config with one setting changed: torch threads 2, batch size
256/4096, n_epochs 5 (and combinations). It measures speed only, not what the setting does to
learning.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import contextlib
import copy
import datetime as _dt
import io
import json
import re
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import yaml
from _common import background_jobs, load_avg, machine, write_section

from ewip_bullet.schema import load_yaml_file

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path(__file__).with_name("RESULTS.md")
SECTION = "## Training end to end"
CONFIGS = {"pybullet": ROOT / "train/configs/ppo_eh_tuned.yaml", "analytic": ROOT / "train/configs/ppo_eh_analytic.yaml"}

#: The sweep: (label, overrides of the analytic config's ppo block).
SWEEP = [
    ("threads 2", {"torch_threads": 2}),
    ("batch 256", {"batch_size": 256}),
    ("batch 4096", {"batch_size": 4096}),
    ("n_epochs 5", {"n_epochs": 5}),
    ("batch 4096, threads 2", {"batch_size": 4096, "torch_threads": 2}),
    ("batch 4096, n_epochs 5", {"batch_size": 4096, "n_epochs": 5}),
    ("n_envs 128, n_steps 32", {"n_envs": 128, "n_steps": 32}),
    ("n_envs 128, n_steps 32, batch 4096", {"n_envs": 128, "n_steps": 32, "batch_size": 4096}),
]


class Timers:
    """Class-level wrappers that add each call's wall time to a named total."""

    def __init__(self) -> None:
        self.total: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._undo: list = []
        self._state = {"eval": 0}

    def wrap(self, cls, name: str, key: str) -> None:
        orig = getattr(cls, name)  # a plain function (inherited ones too)
        total, calls, clock, state = self.total, self.calls, time.perf_counter, self._state

        def timed(*args, **kwargs):
            # Calls made during an evaluation (its env steps) count only towards "eval".
            if state["eval"] and key != "eval":
                return orig(*args, **kwargs)
            t0 = clock()
            state["eval"] += key == "eval"
            try:
                return orig(*args, **kwargs)
            finally:
                state["eval"] -= key == "eval"
                total[key] += clock() - t0
                calls[key] += 1

        own = name in cls.__dict__
        setattr(cls, name, timed)
        self._undo.append((cls, name, orig, own))

    def __enter__(self) -> Timers:
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import CallbackList
        from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        from ewip_bullet.envs.vector import EWIPVectorEnv
        from ewip_bullet.training.harness import Run
        from ewip_bullet.training.sb3 import SB3Learner

        self.wrap(OnPolicyAlgorithm, "collect_rollouts", "collect")
        self.wrap(PPO, "train", "train")
        self.wrap(VecNormalize, "step_wait", "env_stack")
        self.wrap(DummyVecEnv, "step_wait", "env")
        self.wrap(EWIPVectorEnv, "step", "env")
        self.wrap(CallbackList, "on_step", "callbacks")
        self.wrap(Run, "_evaluate", "eval")
        self.wrap(SB3Learner, "save_checkpoint", "checkpoint")
        return self

    def __exit__(self, *exc) -> None:
        for cls, name, orig, own in reversed(self._undo):
            if own:
                setattr(cls, name, orig)
            else:
                delattr(cls, name)


def _config(kind: str, overrides: dict, eval_freq: int, steps: int, tmp: Path, label: str) -> Path:
    cfg = load_yaml_file(CONFIGS[kind], extends=True)   # its base resolved
    body = cfg["ppo"]
    body.update({"stop_on_success": False, "eval_freq": int(eval_freq), "checkpoint_freq": 10 * int(steps) + 10**9})
    body.update(copy.deepcopy(overrides))
    path = tmp / f"{CONFIGS[kind].stem}__{re.sub(r'[^a-z0-9]+', '_', label.lower())}.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return path


def run_one(kind: str, label: str, overrides: dict, steps: int, eval_freq: int, seed: int, tmp: Path) -> dict:
    from ewip_bullet.training.trainer import train

    path = _config(kind, overrides, eval_freq, steps, tmp, label)
    out = tmp / path.stem
    hp = yaml.safe_load(path.read_text())["ppo"]
    load0 = os.getloadavg()[0]
    with Timers() as t, contextlib.redirect_stdout(io.StringIO()):
        t0, c0 = time.perf_counter(), time.process_time()
        train(path, seed=seed, out=out, total_timesteps=steps, progress_bar=False, verbose=0)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    meta = json.loads((out / "run.json").read_text())
    n = int(meta["num_timesteps"])
    tt = dict(t.total)
    ev, ck = tt.get("eval", 0.0), tt.get("checkpoint", 0.0)
    work = wall - ev
    collect = tt.get("collect", 0.0)
    callbacks = tt.get("callbacks", 0.0) - ev  # evaluations run inside CallbackList.on_step
    env_stack, env = tt.get("env_stack", 0.0), tt.get("env", 0.0)
    row = {
        "kind": kind, "label": label, "steps": n, "n_envs": hp["n_envs"], "n_steps": hp["n_steps"],
        "batch_size": hp["batch_size"], "n_epochs": hp["n_epochs"], "torch_threads": hp.get("torch_threads", 1),
        "wall_s": wall, "cpu_s": cpu, "eval_s": ev, "evals": t.calls.get("eval", 0), "checkpoint_s": ck,
        "rate": n / work, "rate_incl_eval": n / wall,
        "collect_s": collect, "env_s": env, "env_wrappers_s": env_stack - env, "callbacks_s": max(callbacks, 0.0),
        "policy_s": collect - env_stack - max(callbacks, 0.0), "train_s": tt.get("train", 0.0),
        "load_start": load0, "load_end": os.getloadavg()[0],
    }
    row["other_s"] = work - collect - row["train_s"]
    return row


def _pct(x: float, whole: float) -> str:
    return f"{x:.1f} s ({100 * x / whole:.0f}%)"


def tables(e2e: list[dict], sweep: list[dict], cmd: str, load_before: str, load_after: str, jobs: list[str],
           eval_freq: int) -> str:
    pb, an = (next(r for r in e2e if r["kind"] == k) for k in ("pybullet", "analytic"))
    ratio = an["rate"] / pb["rate"]
    lines = [
        SECTION, "",
        f"`{cmd}` ({_dt.date.today().isoformat()}). Machine: {machine('torch', 'stable-baselines3', 'pybullet', 'numpy', system=False)}.",
        f"Load average (1/5/15 min): {load_before} before, {load_after} after"
        + (f"; running alongside at the start: {'; '.join(jobs)}." if jobs else "; no other training job at the start."),
        "",
        "PPO-EH, `train()` (what `ewip train` runs) on copies of the shipped configs with `stop_on_success: false`, "
        f"`eval_freq: {eval_freq}` (evaluation on the paper trajectory in PyBullet, timed apart), no checkpoints before "
        "the final save; seed 0. *env steps/s* = env steps / the whole `train()` call minus evaluation (set-up, "
        "learning, saving included).",
        "",
        "| config | backend | envs | env steps | wall [s] | evaluation [s] | env steps/s | incl. evaluation | load 1-min (start/end) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in e2e:
        lines.append(f"| {CONFIGS[r['kind']].name} | {r['kind']} | {r['n_envs']} | {r['steps']:,} | {r['wall_s']:.1f} "
                     f"| {r['eval_s']:.1f} ({r['evals']}×) | {r['rate']:,.0f} | {r['rate_incl_eval']:,.0f} "
                     f"| {r['load_start']:.1f}/{r['load_end']:.1f} |")
    lines += [
        "",
        f"Analytic / PyBullet: **{ratio:.1f}×** env steps/s end to end (target ≥ 5×: "
        + ("met" if ratio >= 5 else "not met") + ").",
        "",
        "### Where the time goes",
        "",
        "Timers around SB3's `collect_rollouts` and `PPO.train` (class-level wrappers, see the script). *env*: "
        "`EWIPVectorEnv.step` (analytic) or `DummyVecEnv.step_wait` (8 PyBullet envs, incl. their Gymnasium wrappers); "
        "*env wrappers*: VecNormalize + VecMonitor (+ the SB3 adapter's info dicts, analytic); *callbacks*: the "
        "trainer's episode logger etc., evaluation excluded; *policy + buffer*: the rest of `collect_rollouts` "
        "(policy forward pass under `no_grad`, gSDE noise, tensor conversion, rollout buffer, GAE); *train()*: PPO's "
        "gradient updates; *other*: set-up, logging and saving. Shares of the wall time minus evaluation.",
        "",
        "| run | torch threads | batch | n_epochs | env steps/s | env | env wrappers | callbacks | policy + buffer "
        "| train() | other | learner (policy + train) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in e2e + sweep:
        work = r["wall_s"] - r["eval_s"]
        learner = r["policy_s"] + r["train_s"]
        name = f"{r['kind']}" + ("" if r["label"] == "shipped" else f", {r['label']}")
        lines.append(
            f"| {name} | {r['torch_threads']} | {r['batch_size']} | {r['n_epochs']} | {r['rate']:,.0f} "
            f"| {_pct(r['env_s'], work)} | {_pct(r['env_wrappers_s'], work)} | {_pct(r['callbacks_s'], work)} "
            f"| {_pct(r['policy_s'], work)} | {_pct(r['train_s'], work)} | {_pct(r['other_s'], work)} "
            f"| {100 * learner / work:.0f}% |")
    if sweep:
        base = an["rate"]
        lines += ["", "Sweep on ppo_eh_analytic (one setting changed from the shipped one; speed only, not learning "
                  "quality): env steps/s relative to the shipped config in this run: "
                  + ", ".join(f"{r['label']} {r['rate'] / base:.2f}×" for r in sweep) + "."]
    lines.append("")
    return "\n".join(lines)


def cprofile(steps: int, seed: int, top: int = 40) -> None:
    """cProfile one analytic run (no evaluation) and print the functions by cumulative and own time."""
    import cProfile
    import pstats

    from ewip_bullet.training.trainer import train

    with tempfile.TemporaryDirectory(prefix="ewip_bench_training_") as tmp:
        path = _config("analytic", {}, 10**12, steps, Path(tmp), "cprofile")
        prof = cProfile.Profile()
        with contextlib.redirect_stdout(io.StringIO()):
            prof.runcall(train, path, seed=seed, out=Path(tmp) / "run", total_timesteps=steps, progress_bar=False,
                         verbose=0)
    st = pstats.Stats(prof)
    st.sort_stats("cumulative").print_stats(top)
    st.sort_stats("tottime").print_stats(top)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000, help="env steps per end-to-end run")
    ap.add_argument("--sweep-steps", type=int, default=None, help="env steps per sweep run (default: --steps)")
    ap.add_argument("--eval-freq", type=int, default=100_000, help="env steps between evaluations")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-sweep", action="store_true", help="only the two end-to-end runs")
    ap.add_argument("--only", choices=sorted(CONFIGS), help="only this end-to-end run (no table written)")
    ap.add_argument("--write", action="store_true", help="write the tables into benchmarks/RESULTS.md")
    ap.add_argument("--cprofile", type=int, metavar="N", default=0,
                    help="instead: cProfile the analytic config for N env steps and print the top functions")
    args = ap.parse_args()
    if args.cprofile:
        cprofile(args.cprofile, args.seed)
        return
    load_before, jobs = load_avg(), background_jobs(100)
    e2e, sweep = [], []
    with tempfile.TemporaryDirectory(prefix="ewip_bench_training_") as tmp:
        for kind in ([args.only] if args.only else ("pybullet", "analytic")):
            r = run_one(kind, "shipped", {}, args.steps, args.eval_freq, args.seed, Path(tmp))
            print(f"[{kind}] {r['steps']} steps in {r['wall_s']:.1f} s (eval {r['eval_s']:.1f} s): "
                  f"{r['rate']:,.0f} env steps/s; load {r['load_end']:.1f}", flush=True)
            e2e.append(r)
        if not (args.no_sweep or args.only):
            for label, over in SWEEP:
                r = run_one("analytic", label, over, args.sweep_steps or args.steps, 10**12, args.seed, Path(tmp))
                print(f"[analytic, {label}] {r['steps']} steps: {r['rate']:,.0f} env steps/s "
                      f"(train() {r['train_s']:.1f} s, collect {r['collect_s']:.1f} s); load {r['load_end']:.1f}",
                      flush=True)
                sweep.append(r)
    print(json.dumps(e2e + sweep, indent=1))
    if args.only:
        return
    cmd = "python benchmarks/bench_training.py " + " ".join(sys.argv[1:])
    text = tables(e2e, sweep, cmd.strip(), load_before, load_avg(), jobs, args.eval_freq)
    print(text)
    if args.write:
        write_section(text, SECTION, RESULTS, keep_notes=True)
        print(f"written to {RESULTS}")


if __name__ == "__main__":
    main()
