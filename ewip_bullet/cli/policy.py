"""``ewip policy``: look after data-only policy folders.

    ewip policy rehash FOLDER    # record the SHA-256 of a folder's files and settings (it records none)
"""

from __future__ import annotations

import argparse
import sys

from ..controllers.policy import rehash_policy


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="ewip policy", description="Look after data-only policy folders.")
    sub = p.add_subparsers(dest="command", required=True)
    rehash = sub.add_parser("rehash", help="record the SHA-256 of a folder's files and settings, so that later "
                            "changes are refused (for a folder that records none; says what it trusts)")
    rehash.add_argument("folder", help="a policy folder (policy.json, actor.safetensors, policy.onnx)")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)

    try:
        lines = rehash_policy(args.folder)
    except (OSError, ValueError) as err:
        print(f"ewip policy rehash: {err}", file=sys.stderr)
        return 2
    print(f"ewip policy rehash: {args.folder}: its hashes are recorded, trusting what it holds now (checked: the "
          "files agree with each other; not checked: where they came from):")
    for line in lines:
        print(f"  {line}")
    return 0
