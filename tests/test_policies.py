"""The shipped trained policies (policies/<variant>/): data-only folders that build the env's
observation and reproduce, as statistics, the evaluation they were picked by."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ("ddpg", "ddpg_eh", "ppo", "ppo_eh")          # the paper protocol's median seeds
TRACKING = ("ppo_eh_tracking", "ddpg_eh_tracking", "sac_eh_tracking")   # the tracking protocol's (SAC: the ablation's)
DATA_FILES = ["actor.safetensors", "policy.json", "policy.onnx"]


def _folder(variant: str) -> Path:
    folder = ROOT / "policies" / variant
    missing = [n for n in DATA_FILES if not (folder / n).exists()]
    assert not missing, (f"policies/{variant} lacks {missing}: train it with 'ewip train train/configs/"
                         f"{variant}_tuned.yaml' and export it with 'ewip train export'")
    return folder


@pytest.mark.parametrize("variant", VARIANTS + TRACKING)
def test_policy_metadata(variant):
    folder = _folder(variant)
    assert sorted(p.name for p in folder.iterdir()) == DATA_FILES  # data only: no model.zip, no pickles
    meta = json.loads((folder / "policy.json").read_text())
    for key in ("algo", "env_id", "control_dt", "error_history", "config", "seed", "steps", "episodes",
                "wall_clock_s", "commit", "format_version", "actor", "normalization"):
        assert key in meta, key
    assert meta["format_version"] == 1
    assert meta["algo"] == variant.split("_")[0]
    assert meta["error_history"] == (6 if "_eh" in variant else 0)
    off_policy = meta["algo"] in ("ddpg", "td3", "sac")   # the DDPG configs' 0.05 s and tanh actor
    assert meta["control_dt"] == (0.05 if off_policy else 0.01)
    preview = meta["env_kwargs"].get("reference_preview") or []
    assert meta["actor"]["layers"][0] == 10 + 2 * meta["error_history"] + len(preview)
    assert bool(preview) == (variant in TRACKING)  # the tracking policies see the reference ahead
    assert not meta["commit"].endswith("+dirty"), f"policies/{variant} was trained from an uncommitted tree"
    assert meta["selection"]["seed"] == meta["seed"]
    assert meta["actor"]["output"] == ("tanh" if off_policy else "clip")
    size = sum(p.stat().st_size for p in folder.iterdir())
    assert size < 2_000_000, f"policies/{variant} is {size} bytes"


@pytest.mark.parametrize("variant", ["ddpg_eh", "ppo_eh", *TRACKING])
def test_controller_builds_the_env_observation(variant):
    """Step by step, for longer than the error history, so its oldest entries age out (with the
    tracking policies' relative observation and preview too)."""
    import gymnasium as gym

    from ewip_bullet.controllers import load_policy

    ctrl = load_policy(_folder(variant))
    assert ctrl.error_history == 6
    n_steps = 20
    options = {k: v for k, v in json.loads((_folder(variant) / "policy.json").read_text())["env_kwargs"].items()
               if k in ("relative_observation", "reference_preview")}
    env = gym.make("EWIP-EH-v0", control_dt=ctrl.control_dt, **options)
    obs, info = env.reset(seed=3)
    ctrl.reset()
    for k in range(n_steps):
        mine = ctrl.observation(info["state"], k * ctrl.control_dt)
        np.testing.assert_allclose(mine, obs, rtol=0, atol=1e-6, err_msg=f"step {k}")
        obs, _, term, trunc, info = env.step(ctrl.policy(mine))
        assert not (term or trunc)
    assert k + 1 > ctrl.error_history
    env.close()


#: Reproduction tolerance, over the same 8 starts the protocol evaluated (DEFAULT_START, seeds
#: 10000 + k): the success count within 3 of 8 and the median RMS x error within a factor of 2 of
#: what policy.json recorded. A learned closed loop is chaotic: on another CPU single runs differ
#: (torch's kernels round differently), so the test compares statistics, with room for that, while a
#: broken observation, normalisation or actor moves them far more.
SUCCESS_SLACK = 3 / 8
RMS_FACTOR = 2.0


@pytest.mark.parametrize("variant", VARIANTS + TRACKING)
def test_policy_reproduces_its_recorded_evaluation(variant):
    """The shipped policy is the median seed of its study (policy.json's ``selection``); on the paper
    trajectory it gives, within the slack above, the numbers recorded when it was picked."""
    from ewip_bullet.controllers import load_policy
    from ewip_bullet.statistics import PAPER_EVALUATION, EvalPlan, evaluate_policy

    folder = _folder(variant)
    selection = json.loads((folder / "policy.json").read_text())["selection"]
    recorded = selection["results"][PAPER_EVALUATION]
    plan = EvalPlan("paper", selection["config"], n_starts=recorded["episodes"])
    rows = evaluate_policy(lambda traj: load_policy(folder, trajectory=traj), plan, variant, selection["seed"])
    success = float(np.mean([r["success"] for r in rows]))
    rms = float(np.median([r["rms_x_error"] for r in rows]))
    print(f"{variant}: success {success:.2f} (recorded {recorded['success_rate']:.2f}), median RMS {rms:.3f} m "
          f"(recorded {recorded['rms_x_error_median']:.3f} m), falls {sum(r['fell'] for r in rows)}")
    assert abs(success - recorded["success_rate"]) <= SUCCESS_SLACK + 1e-9
    assert recorded["rms_x_error_median"] / RMS_FACTOR <= rms <= recorded["rms_x_error_median"] * RMS_FACTOR
