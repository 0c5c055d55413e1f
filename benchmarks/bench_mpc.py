"""MPC timing: the whole ``act`` call, the solver's own time, and the same QP solved by DAQP directly.

Runs the paper's MPC in closed loop on the paper trajectory in PyBullet (1 kHz physics, 1001 control steps)
and reports, for the fast path (``backend="daqp"``, the default: CVXPY's canonical data solved by DAQP
directly) and, per solver, the CVXPY path (``backend="cvxpy"``, ``problem.solve`` every step):

* the first compile (CVXPY canonicalises the DPP problem on its first solve, and the fast path reads its
  affine parameter map; excluded from the act figures),
* median / p99 / max of the whole ``act`` call (CVXPY's parameter substitution, the solver, our fallback
  logic and the bookkeeping included),
* median / p99 of the solver's own time (``problem.solver_stats.solve_time``),
* the floor: the same condensed QP (``MPCController.dense_qp``) at every step's parameters solved by
  ``daqp.solve`` directly, with the time to form f and b from the parameters in numpy counted too,
* max |Δmoves| between the fast path and the CVXPY path, re-solved at every step of the fast path's run.

Usage: ``python benchmarks/bench_mpc.py [--solvers DAQP OSQP CLARABEL] [--no-write]``. Writes the table into
the "MPC timing" section of ``benchmarks/RESULTS.md`` (replacing that section only).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import time
from pathlib import Path

import numpy as np

from ewip_bullet import run_episode
from ewip_bullet.controllers import MPCController

RESULTS = Path(__file__).with_name("RESULTS.md")
SECTION = "## MPC timing"


class Recorder:
    """Delegates to the MPC; records the QP parameters and the solver's time after every act."""

    def __init__(self, mpc: MPCController) -> None:
        self.mpc = mpc
        self.name, self.control_dt, self.trajectory, self.params = mpc.name, mpc.control_dt, mpc.trajectory, mpc.params
        self.records: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self.solve_times: list[float] = []
        self.cpu_times: list[float] = []

    @property
    def last_status(self) -> str:
        return self.mpc.last_status

    def reset(self) -> None:
        self.mpc.reset()

    def act(self, state, t):
        c0 = time.thread_time()
        out = self.mpc.act(state, t)
        self.cpu_times.append(time.thread_time() - c0)
        self.solve_times.append(np.nan if self.mpc.last_solve_time is None else self.mpc.last_solve_time)
        x0, ref, u_prev = self.mpc.last_qp_input
        u = self.mpc.last_moves
        self.records.append((x0.copy(), ref.copy(), u_prev.copy(), None if u is None else u.copy()))
        return out


def machine_info() -> str:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    import cvxpy
    import daqp  # noqa: F401
    from importlib.metadata import version

    return (f"{os.cpu_count()} cores (nproc), {cpu}; Python {platform.python_version()}, "
            f"cvxpy {cvxpy.__version__}, daqp {version('daqp')}, osqp {version('osqp')}, "
            f"clarabel {version('clarabel')}, numpy {np.__version__}")


def bench_solver(solver: str, backend: str) -> dict:
    mpc = MPCController(solver=solver, backend=backend, compile=False)
    rest = np.zeros(10)
    rest[1], rest[4] = mpc.params.wheel_radius, mpc.params.link_length_nominal
    t0 = time.perf_counter()
    mpc.act(rest, 0.0)  # the first solve compiles the problem
    compile_s = time.perf_counter() - t0
    rec = Recorder(mpc)
    log = run_episode(rec)
    ct = log.compute_time
    st = np.asarray(rec.solve_times, dtype=float)
    ok = sum(s in ("optimal", "optimal_inaccurate") for s in log.info["solver_status"])
    label = f"{solver}, fast path (default)" if backend == "daqp" else f"{solver} via CVXPY"
    return {"solver": label, "compile": compile_s, "act": ct, "solve": st, "log": log, "rec": rec, "ok": ok}


def bench_floor(rec: Recorder) -> dict:
    """The dense QP at each recorded step by ``daqp.solve``; and the CVXPY path's moves there."""
    import daqp

    mpc = rec.mpc
    reference = MPCController(backend="cvxpy")
    build, solve, diffs, path_diffs = [], [], [], []
    for x0, ref, u_prev, u_cvx in rec.records:
        t0 = time.perf_counter()
        H, f, A, bu, bl = mpc.dense_qp(x0, ref, u_prev)
        t1 = time.perf_counter()
        x, _, flag, info = daqp.solve(H, f, A, bu, bl)
        t2 = time.perf_counter()
        build.append(t1 - t0)
        solve.append(t2 - t1)
        if flag == 1 and u_cvx is not None:
            diffs.append(np.max(np.abs(np.asarray(x)[: mpc.m * 2] - u_cvx)))
        _, u_ref = reference.solve_qp(x0, ref, u_prev)
        if u_ref is not None and u_cvx is not None:
            path_diffs.append(np.max(np.abs(u_ref - u_cvx)))
    return {"build": np.asarray(build), "solve": np.asarray(solve), "max_diff": max(diffs) if diffs else np.nan,
            "path_diff": max(path_diffs) if path_diffs else np.nan}


def ms(a, q) -> str:
    return f"{np.nanpercentile(a, q) * 1e3:.2f}"


def table(results: list[dict], floor: dict) -> str:
    lines = [
        "| path | first compile [ms] | act median [ms] | act p99 [ms] | act max [ms] "
        "| act CPU median [ms] | act CPU p99 [ms] | solver median [ms] | solver p99 [ms] | steps solved "
        "| RMS x err [cm] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        cpu = np.asarray(r["rec"].cpu_times)
        lines.append(
            f"| {r['solver']} | {r['compile'] * 1e3:.0f} | {ms(r['act'], 50)} | {ms(r['act'], 99)} "
            f"| {ms(r['act'], 100)} | {ms(cpu, 50)} | {ms(cpu, 99)} | {ms(r['solve'], 50)} | {ms(r['solve'], 99)} "
            f"| {r['ok']}/{len(r['act'])} | {r['log'].rms_x_error * 100:.2f} |")
    total = floor["solve"] + floor["build"]
    lines.append(
        f"| floor: `daqp.solve` on the dense QP | — | {ms(total, 50)} | {ms(total, 99)} | {ms(total, 100)} "
        f"| — | — | {ms(floor['solve'], 50)} | {ms(floor['solve'], 99)} | — | — |")
    return "\n".join(lines)


def write_section(text: str) -> None:
    old = RESULTS.read_text() if RESULTS.exists() else "# Benchmark results\n"
    pattern = re.compile(rf"^{re.escape(SECTION)}\n.*?(?=^## |\Z)", re.S | re.M)
    if pattern.search(old):
        new = pattern.sub(lambda _m: text.rstrip("\n") + "\n\n", old)
    else:
        new = old.rstrip("\n") + "\n\n" + text
    RESULTS.write_text(new.rstrip("\n") + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--solvers", nargs="+", default=["DAQP", "OSQP", "CLARABEL"])
    parser.add_argument("--no-write", action="store_true", help="print only; leave RESULTS.md alone")
    args = parser.parse_args()

    load_before = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    print("running DAQP, fast path ...", flush=True)
    results = [bench_solver("DAQP", "daqp")]
    for solver in args.solvers:
        print(f"running {solver} via CVXPY ...", flush=True)
        results.append(bench_solver(solver, "cvxpy"))
    floor = bench_floor(results[0]["rec"])
    info = machine_info()
    load = ", ".join(f"{v:.1f}" for v in os.getloadavg())
    body = table(results, floor)
    fast, floor_total = results[0]["act"], floor["solve"] + floor["build"]
    ratio = np.median(fast) / np.median(floor_total)
    cvxpy_daqp = next((r for r in results if r["solver"] == "DAQP via CVXPY"), None)
    speedup = ("" if cvxpy_daqp is None
               else f"; {np.median(cvxpy_daqp['act']) / np.median(fast):.1f}× faster than DAQP via CVXPY")
    fast_cpu = np.asarray(results[0]["rec"].cpu_times)
    verdict = (f"Fast path: act median = {ratio:.2f}× the floor's (target ≤ 1.5×), p99 {ms(fast, 99)} ms wall, "
               f"{ms(fast_cpu, 99)} ms CPU (target ≤ 1 ms){speedup}; max |Δmoves| vs the CVXPY path, "
               "at every step of its run: "
               f"{floor['path_diff']:.1e} (target ≤ 1e-6).")
    text = (
        f"{SECTION}\n\n"
        f"`python benchmarks/bench_mpc.py` ({time.strftime('%Y-%m-%d')}). Machine: {info}; "
        f"load average (1/5/15 min) {load_before} before the run, {load} after it "
        "(a shared machine: other jobs ran alongside).\n\n"
        "The paper's MPC (p = 100, m = 15, condensed: 30 moves + 2 slacks, 400 soft θ/l rows, input bounds)\n"
        "in closed loop on the paper trajectory in PyBullet at 1 kHz, 1001 `act` calls at 100 Hz. "
        "*act* is the whole\n`MPCController.act` call (parameter handling, solver, fallback logic, bookkeeping). "
        "The *fast path*\n(`backend=\"daqp\"`, the default) reads CVXPY's DAQP problem data once, as an affine "
        "map of the parameters,\nand each step forms the linear term and bounds with one matrix-vector product "
        "and solves on a DAQP\nworkspace set up once (`daqp.Model`); *via CVXPY* (`backend=\"cvxpy\"`) calls "
        "`problem.solve` every step.\n*first compile* is the first solve, when CVXPY canonicalises the DPP "
        "problem, and the fast path then probes CVXPY's\ndata for its affine map (excluded from *act*). "
        "*solver* is\nthe solver's own time (`problem.solver_stats.solve_time`, DAQP's `info[\"solve_time\"]`). The floor solves the same QP, at each step's parameters, "
        "with\n`daqp.solve` directly (its setup, the factorisation of H, every call); its *act* columns "
        f"include forming f and b in numpy\n(max |Δmoves| vs the fast path: {floor['max_diff']:.1e}).\n"
        "*act CPU* is the same call's thread CPU time (`time.thread_time`), which leaves out the time the\n"
        "process waited for a core: the wall figures depend on what else runs on the machine.\n"
        "Requirement: act median ≤ 5 ms and p99 ≤ 10 ms. (Clarabel's self-reported solve time can exceed the\n"
        "whole act call: it is Clarabel's own accounting, not comparable with the other solvers'. DAQP's own\n"
        "time leaves out its setup and the Python marshalling, which the floor's solver column includes.)\n"
        f"{verdict}\n\n"
        f"{body}\n"
    )
    print("\n" + text)
    if not args.no_write:
        write_section(text)
        print(f"wrote the '{SECTION}' section of {RESULTS}")


if __name__ == "__main__":
    main()
