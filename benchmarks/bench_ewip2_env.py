"""Benchmark: the two-wheeled robot's env (EWIP2-Velocity-v0, on the project's TaskCore) beside a bare loop of
the same robot.

Usage::

    python benchmarks/bench_ewip2_env.py            # print the table
    python benchmarks/bench_ewip2_env.py --write    # also write it into benchmarks/RESULTS.md

At the controllers' 100 Hz (10 physics steps of 1 ms per control step) it times, each on its own physics client:

- ``env``: ``EWIP2VelocityEnv.step`` (error_history 0 and 6) under a fixed action, resetting on
  termination/truncation;
- ``bare``: ``EWIP2Sim.step(action, 10)`` and one ``EWIP2Sim.state()``: the physics the env step runs and the
  state it reads, without the task (no observation, reward, validity or info).

The fixed action (zero torques, each leg's force holding half the body's weight) lets the robot topple
forward; the bare loop resets where the env does (a fall, or the end of the 8 s schedule), so both simulate
the same motion. The variants are interleaved step by step, so that load from other processes falls on all
alike, and each rate is 1 / the median step time.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from _common import machine, write_section
from ewip_bullet.envs.ewip2_env import EWIP2VelocityEnv
from ewip_bullet.robots.ewip2 import task
from ewip_bullet.robots.ewip2.commands import command_suite

RESULTS = Path(__file__).with_name("RESULTS.md")
SECTION = "## Two-wheeled env speed"


def _hold(env: EWIP2VelocityEnv) -> np.ndarray:
    """Normalized: no torque, each leg carrying half the body's weight."""
    p = env.params
    leg = 0.5 * p.body_mass * p.side.gravity / p.side.f_in_max
    return np.array([0.0, 0.0, leg, leg], dtype=np.float32)


def _env_stepper(env: EWIP2VelocityEnv):
    env.reset(seed=0)
    action, step, reset = _hold(env), env.step, env.reset

    def one() -> None:
        _, _, term, trunc, _ = step(action)
        if term or trunc:
            reset()

    return one


def _bare_stepper(env: EWIP2VelocityEnv):
    env.reset(seed=0)
    sim = env.sim
    start = sim.state()
    physical = _hold(env).astype(float) * np.array(env.action_scale)
    n, steps = env.n_substeps, env.core.max_steps
    k = [0]

    def one() -> None:
        sim.step(physical, n)
        s = sim.state()
        k[0] += 1
        if task.fell(s) or k[0] >= steps:
            sim.reset(start)
            k[0] = 0

    return one


def run(rounds: int, seconds: float) -> dict:
    hold = command_suite()["hold"]
    envs = {name: EWIP2VelocityEnv(commands=hold, error_history=6 if name == "env_eh" else 0)
            for name in ("bare", "env", "env_eh")}
    steppers = {"bare": _bare_stepper(envs["bare"]), "env": _env_stepper(envs["env"]),
                "env_eh": _env_stepper(envs["env_eh"])}
    steps = max(50, int(seconds * 1000))
    times = {name: np.empty(rounds * steps) for name in steppers}
    clock = time.perf_counter
    for i in range(rounds * steps):
        for name, one in steppers.items():
            t0 = clock()
            one()
            times[name][i] = clock() - t0
    for e in envs.values():
        e.close()
    return {"steps": steps, **{name: 1.0 / float(np.median(t)) for name, t in times.items()}}


def table(r: dict, rounds: int) -> str:
    return "\n".join([
        SECTION,
        "",
        f"`python benchmarks/bench_ewip2_env.py --write` (variants interleaved step by step, {rounds}×{r['steps']} "
        f"steps each, rate = 1/median step time; control_dt 0.01 s, 10 physics steps of 1 ms; load average "
        f"{os.getloadavg()[0]:.1f} at the end).",
        f"Machine: {machine('pybullet', 'numpy', 'gymnasium')}.",
        "",
        "| bare EWIP2Sim.step+state [steps/s] | EWIP2-Velocity-v0 [steps/s] | EWIP2-Velocity-EH-v0 [steps/s] "
        "| env / bare |",
        "|---:|---:|---:|---:|",
        f"| {r['bare']:,.0f} | {r['env']:,.0f} | {r['env_eh']:,.0f} | {r['env'] / r['bare']:.0%} / "
        f"{r['env_eh'] / r['bare']:.0%} |",
        "",
        "The issue's target: the env at ≥ 0.8 of the bare loop of the same robot.",
        "",
    ])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4, help="number of blocks of steps per variant")
    ap.add_argument("--seconds", type=float, default=0.5, help="approximate seconds per variant and round")
    ap.add_argument("--write", action="store_true", help="write the table into benchmarks/RESULTS.md")
    args = ap.parse_args()
    text = table(run(args.rounds, args.seconds), args.rounds)
    print(text)
    if args.write:
        write_section(text, SECTION)


if __name__ == "__main__":
    main()
