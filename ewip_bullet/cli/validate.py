"""``ewip validate``: compare PyBullet with the analytic model (table + PNG)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..params import EWIPParams
from ..validation import TOLERANCE, default_cases, error_table, plot, run_case


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip validate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="results/validation", help="folder for the table and PNG")
    parser.add_argument("--physics-dt", type=float, nargs="+", default=[1e-3, 5e-4],
                        help="physics steps to compare (default: 1e-3 5e-4)")
    args = parser.parse_args(argv)
    params = EWIPParams()
    cases = default_cases(params)
    results = [run_case(c, dt, params) for dt in args.physics_dt for c in cases]
    table = error_table(results)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "agreement.md").write_text(table + "\n")
    png = plot([r for r in results if r.physics_dt == args.physics_dt[0]], out / "agreement.png")
    print(table)
    worst = {n: max(r.max_error(n) for r in results if r.physics_dt == args.physics_dt[0]) for n in TOLERANCE}
    ok = all(worst[n] <= TOLERANCE[n] for n in TOLERANCE)
    print(f"\nworst at {args.physics_dt[0]:g} s: " + ", ".join(f"{n} {worst[n]:.2e} (≤ {TOLERANCE[n]:g})" for n in worst)
          + ("  OK" if ok else "  EXCEEDS TOLERANCE"))
    print(f"wrote {out / 'agreement.md'} and {png}")
    return 0 if ok else 1
