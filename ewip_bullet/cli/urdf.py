"""``ewip urdf``: generate the URDF from the default EWIPParams."""

from __future__ import annotations

import argparse

from ..urdf import DEFAULT_URDF_PATH, write_urdf


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip urdf", description="Generate the E-WIP URDF from EWIPParams defaults.")
    parser.add_argument("--out", default=str(DEFAULT_URDF_PATH), help="output path (default: urdf/ewip.urdf)")
    args = parser.parse_args(argv)
    print(write_urdf(args.out))
    return 0
