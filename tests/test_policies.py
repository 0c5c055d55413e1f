"""The shipped trained policies (policies/<variant>/) complete the paper trajectory in PyBullet:
no fall (|θ| < π/4 for the whole 10 s) and within 10 cm of the 2 m goal at the end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("ddpg", "ddpg_eh", "ppo", "ppo_eh")


def _folder(variant: str) -> Path:
    folder = ROOT / "policies" / variant
    if not (folder / "policy.json").exists() or not (folder / "model.zip").exists():
        pytest.skip(f"policies/{variant} is not shipped yet (no policy.json + model.zip): train it with "
                    f"'ewip train train/configs/{variant}_tuned.yaml' and export it with 'ewip train export'")
    return folder


@pytest.mark.parametrize("variant", VARIANTS)
def test_policy_metadata(variant):
    meta = json.loads((_folder(variant) / "policy.json").read_text())
    for key in ("algo", "env_id", "control_dt", "error_history", "config", "seed", "steps", "episodes",
                "wall_clock_s", "commit"):
        assert key in meta, key
    assert meta["algo"] == variant.split("_")[0]
    assert meta["error_history"] == (6 if variant.endswith("_eh") else 0)
    assert meta["control_dt"] == (0.05 if variant.startswith("ddpg") else 0.01)
    size = sum(p.stat().st_size for p in _folder(variant).iterdir())
    assert size < 2_000_000, f"policies/{variant} is {size} bytes"


@pytest.mark.parametrize("variant", VARIANTS)
def test_policy_completes_the_paper_trajectory(variant):
    from ewip_bullet.controllers import load_policy
    from ewip_bullet.runner import run_episode
    from ewip_bullet.trajectory import PAPER_TRAJECTORY

    ctrl = load_policy(_folder(variant))
    log = run_episode(ctrl, PAPER_TRAJECTORY)
    assert not log.fell
    assert np.all(np.abs(log.state[:, 2]) < math.pi / 4)
    assert log.t[-1] == pytest.approx(PAPER_TRAJECTORY.duration)      # the whole 10 s
    assert abs(log.state[-1, 0] - 2.0) < 0.10, f"ends at x = {log.state[-1, 0]:.3f} m"
    print(f"{variant}: RMS x error {log.rms_x_error:.3f} m, final {log.final_x_error:.3f} m")
