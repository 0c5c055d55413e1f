"""``ewip validate``: compare PyBullet and MuJoCo with the analytic model (table + PNG).

``--robot ewip`` (the default) is the planar E-WIP in both engines; ``--robot ewip2`` the two-wheeled robot in
PyBullet, in the four classes of motion of issue 34 (``ewip_bullet/robots/ewip2/validation.py``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ..params import EWIPParams
from ..validation import ENGINES, TOLERANCE, default_cases, error_table, plot, run_case


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip validate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/validation", help="folder for the table and PNG")
    parser.add_argument("--physics-dt", type=float, nargs="+", default=[1e-3, 5e-4],
                        help="physics steps to compare (default: 1e-3 5e-4)")
    parser.add_argument("--engines", nargs="+", choices=ENGINES, default=None,
                        help="engines to run against the model (default: pybullet mujoco; pybullet for ewip2)")
    parser.add_argument("--robot", choices=("ewip", "ewip2"), default="ewip",
                        help="ewip: the planar E-WIP; ewip2: the two-wheeled robot (PyBullet only)")
    args = parser.parse_args(argv)
    if args.robot == "ewip2":
        if args.engines not in (None, ["pybullet"]):
            parser.error("--robot ewip2 runs in pybullet only (its MuJoCo simulation does not exist yet)")
        return _two_wheeled(args)
    args.engines = list(ENGINES) if args.engines is None else args.engines
    if "pybullet" not in args.engines:
        parser.error("--engines must include pybullet (the reference engine of the table)")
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
    from ..robots.ewip2 import validation

    cases = validation.cases()
    results = [validation.run_case(c, physics_dt=dt) for dt in args.physics_dt for c in cases]
    table = validation.error_table(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "agreement_ewip2.md").write_text(table + "\n")
    png = validation.plot([r for r in results if r.physics_dt == args.physics_dt[0]], out / "agreement_ewip2.png")
    print(table)
    ok = all(r.within_tolerance() for r in results if r.physics_dt == args.physics_dt[0])
    print(f"\nPyBullet at {args.physics_dt[0]:g} s: " + ("every class within the bounds  OK" if ok else "EXCEEDS TOLERANCE"))
    print(f"wrote {out / 'agreement_ewip2.md'} and {png}")
    return 0 if ok else 1
