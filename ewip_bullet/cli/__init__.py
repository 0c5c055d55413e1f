"""The ``ewip`` command: one subcommand per job, each parsed in its own module of this package.

Each entry maps a subcommand to ``module:function``; the function takes the remaining argument
list, parses it, and calls one library function. No library module owns a command line. Modules
are imported only when their command runs.
"""

from __future__ import annotations

import importlib
import os
import sys

COMMANDS = {
    "eval": ("ewip_bullet.cli.eval", "main", "run the paper's comparison: metrics, figures, MP4 videos"),
    "validate": ("ewip_bullet.cli.agreement", "main", "compare PyBullet and MuJoCo with the analytic model (table + PNG)"),
    "sim2sim": ("ewip_bullet.cli.sim2sim", "main", "judge every controller in PyBullet and in MuJoCo from the same starts"),
    "mpc": ("ewip_bullet.cli.mpc", "main", "run the MPC (or --controller lqr) on the paper trajectory (log + PNG)"),
    "train": ("ewip_bullet.cli.train", "main", "train an RL agent from a YAML config; export or report runs"),
    "study": ("ewip_bullet.cli.study", "main", "run a grid of training runs (variants x seeds) on Ray"),
    "tune": ("ewip_bullet.cli.tune", "main", "search hyperparameters on Ray Tune (TPE + ASHA); rerun to resume"),
    "stats": ("ewip_bullet.cli.stats", "main", "IQM and bootstrap CIs over seeds from a study's evaluations"),
    "curves": ("ewip_bullet.cli.curves", "main", "learning curves over seeds (IQM, bootstrap CIs) of a study's runs"),
    "claims": ("ewip_bullet.cli.claims", "main", "the paper's claims table from the committed results"),
    "urdf": ("ewip_bullet.cli.urdf", "main", "generate a robot's URDF from its default parameters (--robot ewip2)"),
    "jump": ("ewip_bullet.cli.jump", "main", "the step-climbing task: tune the scripted jump, evaluate climbers"),
    "policy": ("ewip_bullet.cli.policy", "main", "policy folders: 'rehash' records the hashes of one that has none"),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: ewip COMMAND [ARGS]\n\ncommands:")
        for name, (_, _, help_) in COMMANDS.items():
            print(f"  {name:10s} {help_}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"ewip: unknown command {name!r}; choose from {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    module, function, _ = COMMANDS[name]
    try:
        result = getattr(importlib.import_module(module), function)(rest)
    except KeyboardInterrupt:
        print(f"ewip {name}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # one line naming what failed; the traceback on request
        if os.environ.get("EWIP_DEBUG", "") == "1":
            raise
        print(f"ewip {name}: {type(err).__name__}: {err} (EWIP_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 1
    return int(result or 0)

