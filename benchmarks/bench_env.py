"""Benchmark: EWIPEnv steps per second beside the bare PyBullet stepping it does, and render time.

Usage::

    python benchmarks/bench_env.py            # print the table
    python benchmarks/bench_env.py --write    # also write it into benchmarks/RESULTS.md

For each control period (0.05 s and 0.01 s at a 1 kHz physics step) it times, on one
process and one physics client each:

- ``env``: ``EWIPEnv.step`` (error_history 0 and 6) with a constant action, resetting
  on termination/truncation (no rendering);
- ``EWIPSim``: ``EWIPSim.step(tau, f_in, n_substeps)`` + one ``EWIPSim.state()``;
- ``EWIP-v0 MuJoCo``: ``EWIPEnv(backend="mujoco")``, the same URDF in MuJoCo, stepped as ``env``;
- ``bare``: the raw PyBullet calls the env step makes: per substep
  ``setJointMotorControlArray`` (torque) + ``stepSimulation``, then one
  ``getJointStates`` into a 10-vector; no env logic.

The bare loops reset the robot where the env would (a fall past π/4 or the end of the
trajectory), so every variant simulates the same motion. Each variant has its own env
and physics client; they are interleaved step by step (so load from other processes
falls on all alike), and each rate is 1 / the median step time, which a preempted
step does not move. The render
time is the mean over frames of ``render_mode="rgb_array"`` at 640×480.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np
import pybullet

from _common import machine, write_section
from ewip_bullet import EWIPEnv

RESULTS = Path(__file__).with_name("RESULTS.md")
SECTION = "## Environment speed"
HOLD = np.array([0.0, 0.245], np.float32)  # zero torque, link force ≈ the bob's weight


def _env_stepper(env: EWIPEnv):
    """One control step of the env (reset on termination/truncation)."""
    env.reset(seed=0)
    step, reset = env.step, env.reset

    def one() -> None:
        _, _, term, trunc, _ = step(HOLD)
        if term or trunc:
            reset()

    return one


def _sim_stepper(env: EWIPEnv):
    """EWIPSim.step + one state(), resetting where the env would."""
    sim = env.sim
    env.reset(seed=0)
    start = sim.state()
    tau, f_in = float(HOLD[0]) * env.params.tau_max, float(HOLD[1]) * env.params.f_in_max
    n, max_steps, limit = env.n_substeps, env.max_steps, env.max_abs_theta
    k = [0]

    def one() -> None:
        sim.step(tau, f_in, n)
        s = sim.state()
        k[0] += 1
        if abs(s[2]) > limit or k[0] >= max_steps:
            sim.reset(start)
            k[0] = 0

    return one


def _bare_stepper(env: EWIPEnv):
    """The raw PyBullet calls of one env step, resetting where the env would."""
    sim = env.sim
    env.reset(seed=0)
    start = sim.state()
    cid, robot, joints, state_joints = sim.client_id, sim.robot_id, sim._actuated_joints, sim._joint_ids
    tau, f_in = float(HOLD[0]) * env.params.tau_max, float(HOLD[1]) * env.params.f_in_max
    forces = [tau, -tau, f_in]
    control, step_sim, get = pybullet.setJointMotorControlArray, pybullet.stepSimulation, pybullet.getJointStates
    torque = pybullet.TORQUE_CONTROL
    n, max_steps, limit = env.n_substeps, env.max_steps, env.max_abs_theta
    k = [0]

    def one() -> None:
        for _ in range(n):
            control(robot, joints, torque, forces=forces, physicsClientId=cid)
            step_sim(physicsClientId=cid)
        out = np.empty(10)
        for j, (q, qd, _, _) in enumerate(get(robot, state_joints, physicsClientId=cid)):
            out[j], out[j + 5] = q, qd
        k[0] += 1
        if abs(out[2]) > limit or k[0] >= max_steps:
            sim.reset(start)
            k[0] = 0

    return one


def _render_ms(frames: int) -> float | None:
    try:
        import ewip_bullet.media.render  # noqa: F401
    except ImportError:
        return None
    env = EWIPEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.render()  # first frame builds the scene
    total = 0.0
    for _ in range(frames):
        env.step(HOLD)
        t0 = time.perf_counter()
        env.render()
        total += time.perf_counter() - t0
    env.close()
    return 1e3 * total / frames


def run(rounds: int, seconds: float) -> tuple[list[dict], float | None]:
    rows = []
    clock = time.perf_counter
    for control_dt in (0.05, 0.01):
        envs = {name: EWIPEnv(control_dt=control_dt, error_history=6 if name == "env_eh" else 0,
                              backend="mujoco" if name == "env_mujoco" else "pybullet")
                for name in ("bare", "sim", "env", "env_eh", "env_mujoco")}
        steppers = {"bare": _bare_stepper(envs["bare"]), "sim": _sim_stepper(envs["sim"]),
                    "env": _env_stepper(envs["env"]), "env_eh": _env_stepper(envs["env_eh"]),
                    "env_mujoco": _env_stepper(envs["env_mujoco"])}
        steps = max(50, int(seconds * 4000 * 0.01 / control_dt))  # about `seconds` per variant and round
        times = {name: np.empty(rounds * steps) for name in steppers}
        i = 0
        for _ in range(rounds * steps):
            # Interleave the variants step by step, so that load from other processes
            # falls on them alike; time each variant's own steps.
            for name, one in steppers.items():
                t0 = clock()
                one()
                times[name][i] = clock() - t0
            i += 1
        best = {name: 1.0 / float(np.median(t)) for name, t in times.items()}
        for e in envs.values():
            e.close()
        rows.append({"control_dt": control_dt, "substeps": round(control_dt / 1e-3), "steps": steps, **best})
    return rows, _render_ms(20)


def table(rows: list[dict], render_ms: float | None, rounds: int) -> str:
    lines = [
        SECTION,
        "",
        f"`python benchmarks/bench_env.py --write` (variants interleaved step by step, {rounds}×{rows[0]['steps']}/{rows[1]['steps']} steps each, rate = 1/median step time; one process, no rendering; load average {os.getloadavg()[0]:.1f} at the end).",
        f"Machine: {machine('pybullet', 'numpy', 'gymnasium')}.",
        "",
        "| control_dt [s] | substeps | bare PyBullet [steps/s] | EWIPSim.step+state [steps/s] "
        "| EWIP-v0 [steps/s] | EWIP-EH-v0 [steps/s] | env / bare | EWIP-v0 on MuJoCo [steps/s] | MuJoCo / PyBullet env |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['control_dt']:.2f} | {r['substeps']} | {r['bare']:,.0f} | {r['sim']:,.0f} | {r['env']:,.0f} "
            f"| {r['env_eh']:,.0f} | {r['env'] / r['bare']:.0%} / {r['env_eh'] / r['bare']:.0%} "
            f"| {r['env_mujoco']:,.0f} | {r['env_mujoco'] / r['env']:.2f}× |"
        )
    lines += [
        "",
        "A step is one control step (`substeps` physics steps of 1 ms). Simulated seconds per wall second = "
        "steps/s × control_dt.",
        "",
        "Render (`render_mode=\"rgb_array\"`, 640×480, TinyRenderer): "
        + (f"{render_ms:.1f} ms per frame (mean of 20)." if render_ms is not None else "not measured (no ewip_bullet.media.render)."),
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=4, help="number of blocks of steps per variant")
    ap.add_argument("--seconds", type=float, default=0.25, help="approximate seconds per variant and round")
    ap.add_argument("--write", action="store_true", help="write the table into benchmarks/RESULTS.md")
    args = ap.parse_args()
    rows, render_ms = run(args.rounds, args.seconds)
    text = table(rows, render_ms, args.rounds)
    print(text)
    if args.write:
        write_section(text, SECTION, RESULTS)
        print(f"written to {RESULTS}")
    assert all(math.isfinite(r["env"]) for r in rows)


if __name__ == "__main__":
    main()
