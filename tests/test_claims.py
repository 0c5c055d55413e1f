"""The claims table: every claim gets numbers and a verdict, and verdicts follow the numbers."""

import numpy as np
import pytest

from ewip_bullet.evaluation import claims as cl


def _episodes(values: dict, seeds=1, starts=6):
    rng = np.random.default_rng(0)
    rows = []
    for variant, v in values.items():
        for s in range(seeds):
            for e in range(starts):
                jitter = 1 + 0.02 * rng.standard_normal()
                rows.append({"protocol": "shipped", "config": "shipped", "variant": variant, "seed": str(s),
                             "episode": str(e), "reference": "paper", "rms_x_error": str(v["rms"] * jitter),
                             "final_x_error": str(v["final"] * jitter), "success": str(int(v["final"] < 0.1)),
                             "fell": "0", "energy": str(v["energy"] * jitter), "smoothness": str(v["smooth"] * jitter),
                             "max_abs_theta_final_hold": "0.01", "max_x_dot": str(v["peak"]), "settle_time": "8"})
    return rows


VALUES = {
    "MPC (paper)": dict(rms=0.18, final=0.0001, energy=0.23, smooth=0.0007, peak=0.72),
    "MPC (preview)": dict(rms=0.008, final=0.0001, energy=0.19, smooth=0.0004, peak=0.60),
    "LQR": dict(rms=0.068, final=0.0001, energy=0.51, smooth=0.002, peak=0.89),
    "DDPG": dict(rms=1.1, final=0.22, energy=12.0, smooth=0.37, peak=1.8),
    "DDPG-EH": dict(rms=0.30, final=0.14, energy=17.0, smooth=0.29, peak=1.65),
    "PPO": dict(rms=0.42, final=0.25, energy=7.0, smooth=0.49, peak=0.43),
    "PPO-EH": dict(rms=0.73, final=2.4, energy=11.0, smooth=0.56, peak=3.7),
}
SIMILARITY = [{"figure": "10", "controller": "DDPG-EH", "reference": "MPC (paper)", "correlation": "0.70",
               "rms_difference": "0.46"}]
FIRST = [{"variant": "DDPG-EH", "config": "a", "reward": "default", "env_steps": "30000", "episodes": "1", "minutes": "1"},
         {"variant": "DDPG", "config": "b", "reward": "shaped", "env_steps": "70000", "episodes": "1", "minutes": "1"},
         {"variant": "PPO-EH", "config": "c", "reward": "default", "env_steps": "120000", "episodes": "1", "minutes": "1"},
         {"variant": "PPO", "config": "d", "reward": "goal", "env_steps": "580000", "episodes": "1", "minutes": "1"}]


def _verdicts(episodes):
    rows = cl.claims_table(cl.Evidence(episodes, SIMILARITY, FIRST, reps=100))
    assert len(rows) == 12 and all(r["numbers"] and r["verdict"] for r in rows)
    return {r["claim"]: r["verdict"] for r in rows}


VERDICTS = ("reproduced", "partly", "refuted", "inconclusive")


def _kind(verdict: str) -> str:
    """A verdict's decision (its first word), whatever the qualification that follows it."""
    kind = verdict.split(" ")[0].rstrip(":;,")
    assert kind in VERDICTS, verdict
    return kind


def test_every_claim_is_decided_and_one_seed_is_qualified():
    one = _verdicts(_episodes(VALUES))
    assert _kind(one["DDPG uses less wheel power than the MPC"]) == "refuted"   # 12 J against 0.23 J
    assert _kind(one["Every controller peaks at 0.5 m/s"]) == "partly"  # only PPO (0.43 m/s) within 0.1 m/s of it
    assert _kind(one["The MPC falls behind (RL follows the waypoints)"]) == "partly"  # no RL variant follows better
    assert _kind(one["EH variants learn faster"]) == "inconclusive"   # their first successes came under other rewards
    # One seed per variant speaks for the policies, not the algorithms: the same numbers over five seeds
    # are judged without that qualification.
    five = _verdicts(_episodes(VALUES, seeds=5))
    claim = "EH helps both algorithms (lower tracking error)"
    assert one[claim] != five[claim] and _kind(five[claim]) in ("partly", "refuted")


def test_verdicts_follow_the_numbers():
    better = {**VALUES, "DDPG": dict(VALUES["DDPG"], energy=0.1), "DDPG-EH": dict(VALUES["DDPG-EH"], energy=0.1)}
    three, five = _verdicts(_episodes(better, seeds=3)), _verdicts(_episodes(better, seeds=5))
    for v in (three, five):
        assert _kind(v["DDPG uses less wheel power than the MPC"]) == "reproduced"
        assert _kind(v["DDPG-EH is the best RL controller"]) == "reproduced"  # lowest RMS of the four
    worse = {**VALUES, "DDPG-EH": dict(VALUES["DDPG-EH"], rms=2.0)}
    assert _kind(_verdicts(_episodes(worse, seeds=5))["DDPG-EH is the best RL controller"]) == "refuted"


def test_missing_inputs_are_clear_errors(tmp_path, capsys):
    from ewip_bullet.cli.claims import main as claims_main

    assert claims_main(["--episodes", str(tmp_path / "none.csv")]) == 2
    assert "none.csv" in capsys.readouterr().err
    with pytest.raises(ValueError, match="no episodes of 'PPO"):
        cl.claims_table(cl.Evidence(_episodes({k: VALUES[k] for k in ("DDPG", "DDPG-EH")}), SIMILARITY, FIRST, 100))


def test_no_success_within_the_budget_counts_as_slowest():
    first = [dict(r, reward="default") for r in FIRST]
    first[1] = dict(first[1], env_steps="")  # DDPG never succeeded
    v = cl.claims_table(cl.Evidence(_episodes(VALUES, seeds=3), SIMILARITY, first, reps=100))
    row = [r for r in v if r["claim"] == "EH variants learn faster"][0]
    assert "none within the budget" in row["numbers"] and row["verdict"].startswith("reproduced")


def test_learning_speed_is_undecided_when_nothing_succeeded():
    """With no successful run of any variant (e.g. the paper's settings on a short budget) the learning-speed
    claim is neither reproduced nor refuted."""
    first = [dict(r, reward="default", env_steps="", successes="0", seeds="3") for r in FIRST]
    v = {r["claim"]: r["verdict"] for r in cl.claims_table(cl.Evidence(_episodes(VALUES, seeds=3), SIMILARITY, first,
                                                                          reps=100))}
    assert v["EH variants learn faster"].startswith("inconclusive")
    first[0] = dict(first[0], env_steps="30000", successes="2")  # one DDPG-EH seed did: decided again
    v = {r["claim"]: r["verdict"] for r in cl.claims_table(cl.Evidence(_episodes(VALUES, seeds=3), SIMILARITY, first,
                                                                          reps=100))}
    assert not v["EH variants learn faster"].startswith("inconclusive: no run")


def test_first_success_from_a_study_summary():
    summary = [{"variant": v, "seed": str(s), "config": f"{v}.yaml", "status": status, "minutes": "3.0",
                "first_success_steps": steps}
               for v, runs in {"ppo_eh": [("finished", "100000"), ("finished", "160000"), ("finished", "")],
                               "ppo": [("finished", ""), ("finished", ""), ("failed", "")]}.items()
               for s, (status, steps) in enumerate(runs)]
    rows = {r["variant"]: r for r in cl.first_success_from_summary(summary)}
    assert rows["PPO-EH"]["env_steps"] == "160000" and rows["PPO-EH"]["successes"] == "2"
    assert rows["PPO"]["env_steps"] == "" and rows["PPO"]["seeds"] == "2"  # the failed run is left out
