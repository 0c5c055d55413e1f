"""Tables for docs/training.md: training runs and the shipped policies on the paper trajectory.

    ewip train report --runs runs/ddpg_eh_tuned_s0 ... [--policies policies]
"""

from __future__ import annotations

import json
from pathlib import Path

from ..controllers import load_policy
from ..runner import run_episode
from .summary import write_summary


def runs_table(run_dirs: list[Path]) -> str:
    rows = ["| run | config | sample time [s] | env steps | episodes | wall-clock [min] | mean max reward "
            "| first success (steps / episodes / min) | status |", "|---|---|---|---|---|---|---|---|---|"]
    for d in run_dirs:
        s = write_summary(d)
        fs = s["first_success"]
        first = f"{fs['env_steps']} / {fs['episodes']} / {fs['wall_clock_min']}" if fs else "none"
        mmr = s["mean_max_reward"]
        rows.append(f"| {Path(d).name} | `{s['config']}` | {s['sample_time_s']} | {s['env_steps']} | {s['episodes']} "
                    f"| {s['wall_clock_min']} | {mmr:.2f} | {first} | {s['status']} |" if mmr == mmr else
                    f"| {Path(d).name} | `{s['config']}` | {s['sample_time_s']} | {s['env_steps']} | {s['episodes']} "
                    f"| {s['wall_clock_min']} | – | {first} | {s['status']} |")
    return "\n".join(rows)


def policies_table(root: Path) -> str:
    rows = ["| policy | model | env steps | episodes | wall-clock [min] | RMS x error [cm] | final \\|x − 2\\| [cm] "
            "| max \\|θ\\| [rad] | fell |", "|---|---|---|---|---|---|---|---|---|"]
    for v in ("ddpg", "ddpg_eh", "ppo", "ppo_eh"):
        folder = root / v
        if not (folder / "policy.json").exists():
            rows.append(f"| {v} | not shipped | | | | | | | |")
            continue
        meta = json.loads((folder / "policy.json").read_text())
        log = run_episode(load_policy(folder))
        rows.append(f"| {v} | {meta['model']} | {meta['steps']} | {meta['episodes']} | "
                    f"{meta['wall_clock_s'] / 60:.1f} | {100 * log.rms_x_error:.1f} | "
                    f"{100 * abs(log.state[-1, 0] - 2.0):.1f} | {log.max_abs_theta:.3f} | {log.fell} |")
    return "\n".join(rows)
