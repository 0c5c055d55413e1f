"""``ewip mpc``: run the MPC (or the LQR baseline) on the paper's trajectory in PyBullet.

Writes ``<out>/<controller>.npz`` (the :class:`~ewip_bullet.runner.EpisodeLog`) and ``<out>/<controller>.png``
(x with its reference dashed, ẋ, θ and τ against time), and prints the RMS x error, max |θ|, the final error
and the median / 99th percentile of the controller's compute time. As ``ewip eval``, it replaces earlier
results only with ``--force``, and only files it wrote itself (listed in ``<out>/.ewip_mpc``); every other
file in the folder stays.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..controllers import LQRController
from ..media.plotting import plot_log
from ..records.manifest import manifest_files, write_manifest
from ..runner import run_episode


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip mpc", description=__doc__.splitlines()[0])
    parser.add_argument("--controller", choices=("mpc", "lqr"), default="mpc")
    parser.add_argument("--out", default="results/mpc", help="output folder (default: results/mpc)")
    parser.add_argument("--solver", default="DAQP", help="CVXPY QP solver for the MPC (default: DAQP)")
    parser.add_argument("--physics-dt", type=float, default=1e-3, help="physics step [s] (default: 1e-3)")
    parser.add_argument("--no-preview", action="store_true",
                        help="MPC: hold the current reference over the horizon instead of previewing it")
    parser.add_argument("--force", action="store_true", help="replace this controller's earlier results in --out")
    args = parser.parse_args(argv)
    out = Path(args.out)
    problem = _refusal(out, [f"{args.controller}.npz", f"{args.controller}.png"], args.force)
    if problem:
        print(f"ewip mpc: {problem}", file=sys.stderr)
        return 2

    if args.controller == "mpc":
        from ..controllers.mpc import MPCController  # CVXPY (seconds to import) for the MPC only

        controller = MPCController(solver=args.solver, preview=not args.no_preview)
    else:
        controller = LQRController()
    log = run_episode(controller, physics_dt=args.physics_dt)
    npz = log.save(out / f"{args.controller}.npz")
    png = plot_log(log, out / f"{args.controller}.png")
    write_manifest(out, MARKER, sorted((manifest_files(out, MARKER) or set()) | {npz.name, png.name}))
    s = log.summary()
    print(f"controller      {controller.name}")
    if getattr(controller, "compile_time", None) is not None:
        print(f"compile         {controller.compile_time * 1e3:.1f} ms (first solve, before the episode)")
    print(f"fell            {s['fell']}")
    print(f"RMS x error     {s['rms_x_error'] * 100:.2f} cm")
    print(f"max |theta|     {s['max_abs_theta']:.4f} rad ({math.degrees(s['max_abs_theta']):.1f} deg)")
    print(f"final x error   {s['final_x_error'] * 100:.2f} cm at t = {log.t[-1]:.2f} s")
    print(f"act time        median {s['compute_median'] * 1e3:.2f} ms, p99 {s['compute_p99'] * 1e3:.2f} ms")
    if "solver_status" in log.info:
        bad = [st for st in log.info["solver_status"] if st not in ("optimal", "optimal_inaccurate")]
        print(f"solver          {len(log) - len(bad)}/{len(log)} steps solved, {len(bad)} fallbacks")
    print(f"wrote           {npz}\n                {png}")
    return 1 if s["fell"] else 0


#: Lists the files ``ewip mpc`` wrote in its --out folder (the only ones --force replaces).
MARKER = ".ewip_mpc"


def _refusal(out: Path, names: list[str], force: bool) -> str:
    """What forbids writing ``names`` into ``out`` (empty: nothing)."""
    if out.exists() and not out.is_dir():
        return f"--out {out} is a file, not a folder"
    there = [n for n in names if (out / n).exists()]
    if there and not force:
        return f"{out} holds earlier results ({', '.join(there)}); pass --force to replace them, or another --out"
    own = manifest_files(out, MARKER) or set()
    foreign = [n for n in there if n not in own]
    if foreign:
        return (f"{out}: {', '.join(foreign)} not written by ewip mpc (not in {MARKER}); refusing to replace "
                "it, even with --force: move it out, or give another --out")
    return ""
