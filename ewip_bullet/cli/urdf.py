"""``ewip urdf``: generate a robot's URDF from its default parameters.

``--robot ewip`` (the default) writes the planar E-WIP's ``urdf/ewip.urdf`` from ``EWIPParams``;
``--robot ewip2`` the two-wheeled robot's ``urdf/ewip2.urdf`` from ``EWIP2Params``.
"""

from __future__ import annotations

import argparse

from ..robots.ewip import urdf as planar
from ..robots.ewip2 import urdf as ewip2

#: Each robot's URDF generator (its module: ``write_urdf`` and ``DEFAULT_URDF_PATH``).
GENERATORS = {"ewip": planar, "ewip2": ewip2}
ROBOTS = tuple(GENERATORS)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="ewip urdf", description="Generate a robot's URDF from its default parameters.")
    parser.add_argument("--robot", choices=ROBOTS, default="ewip",
                        help="ewip: the planar E-WIP (EWIPParams); ewip2: the two-wheeled robot (EWIP2Params)")
    parser.add_argument("--out", default=None,
                        help="output path (default: urdf/ewip.urdf, or urdf/ewip2.urdf for --robot ewip2)")
    args = parser.parse_args(argv)
    generator = GENERATORS[args.robot]
    print(generator.write_urdf(args.out or str(generator.DEFAULT_URDF_PATH)))
    return 0
