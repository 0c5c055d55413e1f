"""``ewip validate``: compare PyBullet and MuJoCo with the analytic model (table + PNG).

``--robot ewip`` (the default) is the planar E-WIP; ``--robot ewip2`` the two-wheeled robot, in the four classes of
motion of issue 34 (``ewip_bullet/robots/ewip2/agreement.py``). Both run in PyBullet and MuJoCo by default
(``--engines``), each engine against the model, in one table and one overlay.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..robots.ewip.agreement import ENGINES, TOLERANCE, default_cases, error_table, plot, run_case
from ..robots.ewip.params import EWIPParams
from ..robots.ewip2 import agreement as ewip2_agreement


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip validate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/validation", help="folder for the table and PNG")
    parser.add_argument("--physics-dt", type=float, nargs="+", default=[1e-3, 5e-4],
                        help="physics steps to compare (default: 1e-3 5e-4)")
    parser.add_argument("--engines", nargs="+", choices=ENGINES, default=None,
                        help="engines to run against the model (default: pybullet mujoco)")
    parser.add_argument("--robot", choices=("ewip", "ewip2"), default="ewip",
                        help="ewip: the planar E-WIP; ewip2: the two-wheeled robot")
    args = parser.parse_args(argv)
    args.engines = list(ENGINES) if args.engines is None else args.engines
    if "pybullet" not in args.engines:
        parser.error("--engines must include pybullet (the reference engine of the table)")
    if args.robot == "ewip2":
        return _two_wheeled(args)
    params = EWIPParams()
    cases = default_cases(params)
    results = [run_case(c, dt, params, tuple(args.engines)) for dt in args.physics_dt for c in cases]
    table = error_table(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "agreement.md").write_text(table + "\n")
    png = plot([r for r in results if r.physics_dt == args.physics_dt[0]], out / "agreement.png")
    print(table)
    ok = True
    for engine in args.engines:
        worst = {n: max(r.max_error(n, engine) for r in results if r.physics_dt == args.physics_dt[0]) for n in TOLERANCE}
        fine = all(worst[n] <= TOLERANCE[n] for n in TOLERANCE)
        ok &= fine
        print(f"\n{engine}, worst at {args.physics_dt[0]:g} s: "
              + ", ".join(f"{n} {worst[n]:.2e} (≤ {TOLERANCE[n]:g})" for n in worst) + ("  OK" if fine else "  EXCEEDS TOLERANCE"))
    print(f"wrote {out / 'agreement.md'} and {png}")
    return 0 if ok else 1


def _two_wheeled(args: argparse.Namespace) -> int:
    cases = ewip2_agreement.cases()
    engines = tuple(e for e in ewip2_agreement.ENGINES if e in args.engines)
    results = [ewip2_agreement.run_case(c, physics_dt=dt, engines=engines) for dt in args.physics_dt for c in cases]
    table = ewip2_agreement.error_table(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "agreement_ewip2.md").write_text(table + "\n")
    png = ewip2_agreement.plot([r for r in results if r.physics_dt == args.physics_dt[0]], out / "agreement_ewip2.png")
    print(table)
    first = [r for r in results if r.physics_dt == args.physics_dt[0]]
    ok = True
    for engine in engines:
        fine = all(r.within_tolerance(engine) for r in first)
        ok &= fine
        worst = {n: max(r.max_error(n, engine) for r in first) for n in ewip2_agreement.TOLERANCE}
        print(f"\n{engine}, worst at {args.physics_dt[0]:g} s: " + ", ".join(f"{n} {e:.2e}" for n, e in worst.items())
              + ("; every class within the bounds  OK" if fine else "  EXCEEDS TOLERANCE"))
    print(f"wrote {out / 'agreement_ewip2.md'} and {png}")
    return 0 if ok else 1
