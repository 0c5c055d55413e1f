"""``ewip validate``: compare PyBullet and MuJoCo with the analytic model (table + PNG)."""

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
    parser.add_argument("--engines", nargs="+", choices=ENGINES, default=list(ENGINES),
                        help="engines to run against the model (default: pybullet mujoco)")
    args = parser.parse_args(argv)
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
