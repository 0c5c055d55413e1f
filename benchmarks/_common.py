"""What the benchmark scripts share: the machine line, the load, other jobs running, and writing one
section of RESULTS.md. The scripts run as ``python benchmarks/bench_*.py``, so this imports as ``_common``."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import re
import subprocess
from pathlib import Path

RESULTS = Path(__file__).with_name("RESULTS.md")


def machine(*packages: str, system: bool = True) -> str:
    """``N CPUs (nproc: n), <CPU model>; Python x.y, <package versions>[; <OS>]``."""
    cpu = "unknown"
    try:
        m = re.search(r"^model name\s*:\s*(.+)$", Path("/proc/cpuinfo").read_text(), re.MULTILINE)
        cpu = m.group(1).strip() if m else cpu
    except OSError:
        pass
    versions = ", ".join(f"{p} {importlib.metadata.version(p)}" for p in packages)
    line = (f"{os.cpu_count()} CPUs (`nproc`: {len(os.sched_getaffinity(0))}), {cpu}; "
            f"Python {platform.python_version()}" + (f", {versions}" if versions else ""))
    return line + (f"; {platform.system()} {platform.release()}" if system else "")


def load_avg() -> str:
    """The 1/5/15-minute load averages."""
    return ", ".join(f"{x:.2f}" for x in os.getloadavg())


def background_jobs(width: int = 90) -> list[str]:
    """Other ``ewip train`` / benchmark processes running now (for the record beside the numbers)."""
    try:
        out = subprocess.run(["ps", "-eo", "pid,pcpu,args"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return []
    jobs = []
    for line in out.splitlines()[1:]:
        pid, pcpu, args = line.strip().split(None, 2)
        if int(pid) != os.getpid() and ("ewip train" in args or "bench_" in args) and "ps -eo" not in args:
            jobs.append(f"`{args.split('/')[-1][:width]}` ({pcpu}% CPU)")
    return jobs


def write_section(text: str, section: str, path: Path = RESULTS, keep_notes: bool = False) -> None:
    """Replace (or append) ``section`` of RESULTS.md, keeping the other sections; with ``keep_notes``,
    a hand-written ``### Notes`` subsection at the section's end is kept too."""
    old = path.read_text() if path.exists() else "# Benchmark results\n\n"
    pattern = re.compile(rf"^{re.escape(section)}\n.*?(?=^## |\Z)", re.MULTILINE | re.DOTALL)
    m = pattern.search(old)
    if m is None:
        path.write_text(old.rstrip("\n") + "\n\n" + text.rstrip("\n") + "\n")
        return
    notes = m.group(0).find("\n### Notes") if keep_notes else -1
    full = text.rstrip("\n") + ("\n\n" + m.group(0)[notes:].strip("\n") if notes >= 0 else "")
    path.write_text(pattern.sub(lambda _: full + "\n\n", old, count=1).rstrip("\n") + "\n")
