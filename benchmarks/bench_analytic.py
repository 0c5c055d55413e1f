"""Benchmark: AnalyticSim steps per second at N = 1, 64, 256, 1024 beside one EWIPSim.

Usage::

    python benchmarks/bench_analytic.py [--steps 200] [--sizes 256 ...]

One control step is ``step(tau, f_in, n_substeps=10)`` (1 ms physics, 0.01 s control)
plus one ``state()``; a rate counts robot-steps, N / (median step time). Two inputs:

- ``balancing``: the LQR gain (ewip_bullet.controllers.lqr) on each robot's state plus
  uniform noise, computed outside the timed call; robots past |θ| > π/4 are reset;
- ``at stops``: the same with f_in = ±f_max, so every link sits on a joint stop
  (the slower path of the step).

Each for all robots sharing the nominal EWIPParams (the constant-folded code) and, marked
``per-robot params``, for every robot its own (bob mass ×U(0.8, 1.2), friction ×U(0.7, 1.3)
through ``set_params``: the code with the parameters as (N,) arrays).

Variants are interleaved step by step so load from other processes falls on all alike.
Single-threaded: set OMP_NUM_THREADS=1 etc. if numpy's BLAS would spread (it does not
here: the step uses only elementwise operations).
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np

from ewip_bullet.robots.ewip.analytic import AnalyticSim
from ewip_bullet.controllers.lqr import LQRController
from ewip_bullet.robots.ewip.model import REDUCED_INDICES
from ewip_bullet.robots.ewip.params import EWIPParams
from ewip_bullet.robots.ewip.sim import EWIPSim

SIZES = (1, 64, 256, 1024)
SUBSTEPS = 10


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=200, help="timed control steps per variant")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="batch sizes N")
    args = parser.parse_args(argv)
    p = EWIPParams()
    ctrl = LQRController(params=p)
    K, u_eq, l0 = ctrl.K, ctrl.u_eq, ctrl.l0
    rng = np.random.default_rng(0)
    limits = np.array([p.tau_max, p.f_in_max])

    def actions(states: np.ndarray, at_stops: bool) -> np.ndarray:
        err = states[:, list(REDUCED_INDICES)]
        err[:, 2] -= l0
        u = u_eq - err @ K.T + rng.uniform(-1, 1, (len(states), 2)) * [0.02, 0.3]
        if at_stops:
            u[:, 1] = np.where(np.arange(len(states)) % 2 == 0, p.f_in_max, -p.f_in_max)
        return np.clip(u, -limits, limits)

    def start(n: int) -> np.ndarray:
        s = np.tile(ctrl_rest, (n, 1))
        s[:, 2] = rng.uniform(-0.05, 0.05, n)
        return s

    ctrl_rest = AnalyticSim(p).rest_state()
    variants = {}  # name -> (step function, robots per step)
    for at_stops, per_robot, n in itertools.product((False, True), (False, True), args.sizes):
        sim = AnalyticSim(p, num_envs=n)
        if per_robot:
            draws = rng.uniform([0.8, 0.7], [1.2, 1.3], (n, 2)) * [p.bob_mass, p.ground_friction]
            sim.set_params(range(n), [p.replace(bob_mass=m, ground_friction=mu) for m, mu in draws])
        sim.reset(start(n))

        def run(sim=sim, n=n, at_stops=at_stops) -> float:
            s = sim.state()
            fallen = np.abs(s[:, 2]) > np.pi / 4
            if fallen.any():
                sim.reset(start(int(fallen.sum())), mask=fallen)
                s = sim.state()
            u = actions(s, at_stops)
            t0 = time.perf_counter()
            sim.step(u[:, 0], u[:, 1], n_substeps=SUBSTEPS)
            sim.state()
            return time.perf_counter() - t0

        name = f"AnalyticSim N={n}" + (", per-robot params" if per_robot else "")
        variants[(name, "at stops" if at_stops else "balancing")] = (run, n)

    bullet = EWIPSim(p)
    bullet.reset(start(1)[0])

    def run_bullet() -> float:
        s = bullet.state()
        if abs(s[2]) > np.pi / 4:
            bullet.reset(start(1)[0])
            s = bullet.state()
        u = actions(s[None], False)[0]
        t0 = time.perf_counter()
        bullet.step(u[0], u[1], n_substeps=SUBSTEPS)
        bullet.state()
        return time.perf_counter() - t0

    variants[("EWIPSim (PyBullet)", "balancing")] = (run_bullet, 1)
    times = {k: [] for k in variants}
    for _ in range(10):  # warm-up
        for k, (fn, _) in variants.items():
            fn()
    for _ in range(args.steps):
        for k, (fn, _) in variants.items():
            times[k].append(fn())
    bullet.close()
    print("| simulator | input | step (10 × 1 ms) [ms] | robot-steps/s |")
    print("|---|---|---|---|")
    for (name, kind), (_, n) in variants.items():
        med = float(np.median(times[(name, kind)]))
        print(f"| {name} | {kind} | {med * 1e3:.3f} | {n / med:,.0f} |")


if __name__ == "__main__":
    main()
