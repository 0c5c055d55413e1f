"""Statistics over seeds: IQM, stratified bootstrap CIs, probability of improvement, the stats CLI."""

import csv
import zlib

import numpy as np
import pytest

from ewip_bullet import statistics as st
from ewip_bullet.cli.stats import main as stats_main


def _rows(variant, rms, seeds=5, episodes=4, success=1):
    rng = np.random.default_rng(zlib.crc32(variant.encode()))  # hash() changes per process
    return [{"protocol": "paper", "config": "tuned", "variant": variant, "seed": s, "episode": e, "reference": "paper",
             "rms_x_error": rms + 0.01 * rng.standard_normal(), "final_x_error": 0.01, "success": success, "fell": 0,
             "energy": 1.0, "smoothness": 0.01, "max_abs_theta_final_hold": 0.01, "max_x_dot": 0.5,
             "settle_time": 7.0}
            for s in range(seeds) for e in range(episodes)]


def test_iqm_ignores_the_outer_quartiles():
    scores = np.array([[0.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 100.0]])
    iqm, lo, hi = st.interval_estimate(scores, reps=200)
    assert iqm == pytest.approx(1.0)
    assert lo <= iqm <= hi


def test_probability_of_improvement_knows_lower_is_better():
    good, bad = np.full((5, 4), 0.1), np.full((5, 4), 0.5)
    p, lo, hi = st.probability_of_improvement(good, bad, higher_is_better=False, reps=200)
    assert p == pytest.approx(1.0) and lo <= p <= hi
    assert st.probability_of_improvement(good, bad, higher_is_better=True, reps=200)[0] == pytest.approx(0.0)
    with pytest.raises(ValueError, match="equal tasks"):
        st.probability_of_improvement(np.zeros((3, 2)), np.zeros((3, 3)))


def test_statistics_table_and_cli(tmp_path, capsys):
    rows = _rows("A", 0.1) + _rows("B", 0.3, success=0)
    path = tmp_path / "episodes.csv"
    st.write_table(rows, path, st.EPISODE_FIELDS)
    out, fig = tmp_path / "stats.csv", tmp_path / "stats.png"
    assert stats_main([str(path), "--out", str(out), "--figure", str(fig), "--reps", "200"]) == 0
    with open(out) as f:
        stats = list(csv.DictReader(f))
    assert list(stats[0]) == list(st.STAT_FIELDS)
    a = {r["metric"]: r for r in stats if r["variant"] == "A"}
    b = {r["metric"]: r for r in stats if r["variant"] == "B"}
    assert float(a["rms_x_error"]["iqm"]) < float(b["rms_x_error"]["iqm"])
    assert float(a["success_rate"]["iqm"]) == 1.0 and float(b["success_rate"]["iqm"]) == 0.0
    assert a["rms_x_error"]["n_seeds"] == "5" and a["rms_x_error"]["n_episodes"] == "20"
    assert float(a["rms_x_error"]["ci_low"]) < float(a["rms_x_error"]["ci_high"])  # a real interval
    assert float(a["rms_x_error"]["ci_low"]) <= float(a["rms_x_error"]["iqm"]) <= float(a["rms_x_error"]["ci_high"])
    assert fig.stat().st_size > 5_000


def test_bad_inputs_are_clear_errors(tmp_path, capsys):
    assert stats_main([str(tmp_path / "none.csv")]) == 2
    assert "none.csv" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("variant,seed\nA,0\n")
    assert stats_main([str(bad)]) == 2
    assert "missing column" in capsys.readouterr().err
    with pytest.raises(ValueError, match="finite"):
        st.interval_estimate(np.array([[np.nan, 1.0]]))


def test_evaluate_controllers_of_an_eval_config(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("trajectory: {hold: 0.2, move: 0.5, distance: 0.2}\ncontrollers:\n  - {name: LQR, kind: lqr}\n")
    rows = st.evaluate_controllers(cfg, st.EvalPlan("shipped", "shipped", n_starts=3))
    assert [r["variant"] for r in rows] == ["LQR"] * 3 and {r["seed"] for r in rows} == {0}
    assert all(r["success"] == 1 and 0.05 < r["rms_x_error"] < 0.2 for r in rows)  # the config's short, fast move
    assert len({r["rms_x_error"] for r in rows}) == 3  # three different starts


def test_one_seed_bootstraps_over_its_episodes():
    rows = _rows("A", 0.1, seeds=1, episodes=12)
    m = st.score_matrix(rows, "rms_x_error")
    assert m.shape == (12, 1)
    iqm, lo, hi = st.interval_estimate(m, reps=200)
    assert lo < iqm < hi
    rate = st.score_matrix([dict(r, success=int(i < 3)) for i, r in enumerate(rows)], "success_rate")
    assert st.interval_estimate(rate, reps=200, aggregate="mean")[0] == pytest.approx(0.25)


def test_evaluations_are_aggregated_apart_and_old_tables_still_read(tmp_path):
    held = [dict(r, evaluation="held_out", reference=f"held_out_{r['episode']}") for r in _rows("A", 0.3)]
    rows = _rows("A", 0.1) + held  # the paper trajectory at 0.1 m, held-out references at 0.3 m
    stats = {(r["evaluation"], r["metric"]): r for r in st.statistics_table(rows, reps=200)}
    assert stats[("paper_trajectory", "rms_x_error")]["iqm"] == pytest.approx(0.1, abs=0.02)
    assert stats[("held_out", "rms_x_error")]["iqm"] == pytest.approx(0.3, abs=0.02)
    old = tmp_path / "old.csv"  # a table from before the evaluation column: its reference decides
    fields = [f for f in st.EPISODE_FIELDS if f not in st.OPTIONAL_FIELDS]
    st.write_table(held, old, fields)
    assert {r["evaluation"] for r in st.read_episodes([old])} == {"held_out"}


def test_median_seed_is_the_middle_of_the_ranking_not_the_best():
    rows = []
    for seed, (success, rms) in enumerate([(1, 0.5), (1, 0.1), (0, 0.05), (1, 0.3), (0, 0.9)]):
        rows += [dict(r, seed=seed, success=success) for r in _rows("A", rms, seeds=1)]
    ranking = [s for s, _, _ in st.seed_ranking(rows)]
    assert ranking == [1, 3, 0, 2, 4]  # successes first, then by RMS
    assert st.median_seed(rows) == 0
    assert st.median_seed([r for r in rows if r["seed"] in (1, 3)]) == 1  # even count: the lower middle


def test_tracking_targets_against_the_baselines():
    def rows(variant, rms, energy, success=1, evaluation="held_out", seeds=3, config="tuned", smoothness=0.01):
        return [dict(r, protocol="tracking", config=config, evaluation=evaluation, energy=energy,
                     abs_theta_last_second=0.01, smoothness=smoothness)
                for r in _rows(variant, rms, seeds=seeds, success=success)]

    episodes = (rows("PPO-EH-T", 0.05, 0.5, smoothness=0.004) + rows("PPO-EH-T", 0.03, 0.5, evaluation="paper_trajectory")
                + rows("PPO-EH-T", 0.05, 0.5, evaluation="push", success=0)
                + rows("LQR", 0.07, 0.8, seeds=1, config="baseline", smoothness=0.002)
                + rows("MPC (preview)", 0.01, 0.2, seeds=1, config="baseline"))
    t = {r["target"]: r for r in st.tracking_targets(episodes, "PPO-EH-T")}
    assert t["held-out success"]["met"] and t["held-out success"]["value"] == 1.0
    assert t["held-out median RMS x error / LQR's"]["value"] == pytest.approx(0.05 / 0.07, rel=0.2)
    assert t["paper trajectory median RMS x error [m]"]["met"]
    assert not t["worst robustness-scenario success"]["met"]  # every push run failed
    assert t["held-out median energy / MPC's"]["value"] == pytest.approx(2.5) and t["held-out median energy / MPC's"]["met"]
    smooth = t["held-out median smoothness (mean |dtau| per step) / LQR's"]
    assert smooth["value"] == pytest.approx(2.0) and not smooth["met"]   # twice the LQR's torque steps
    with pytest.raises(ValueError, match="held-out episodes"):
        st.tracking_targets(episodes, "nobody")
    other = [dict(r, reference="held_out_99") if r["variant"] == "LQR" else r for r in episodes]
    with pytest.raises(ValueError, match="same held-out references"):
        st.tracking_targets(other, "PPO-EH-T")


def test_a_plan_with_scenarios_evaluates_each_on_the_trajectory(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("trajectory: {hold: 0.2, move: 0.5, distance: 0.2}\ncontrollers:\n  - {name: LQR, kind: lqr}\n")
    plan = st.EvalPlan("tracking", "baseline", n_starts=1, scenarios=("push", "bob_mass+20%"), scenario_starts=2)
    rows = st.evaluate_controllers(cfg, plan)
    nominal = rows[0]["evaluation"]
    assert nominal.startswith("trajectory_")  # the config's own trajectory, not mistaken for the paper's
    assert [r["evaluation"] for r in rows] == [nominal, "push", "push", "bob_mass+20%", "bob_mass+20%"]
    assert rows[1]["rms_x_error"] != rows[0]["rms_x_error"]  # the push changed the run
    assert all(r["success"] == 1 for r in rows)


def test_one_seed_against_several_pools_the_episodes():
    """A variant with one seed (n x 1) against one with several (seeds x starts): both read as one task's
    episodes, instead of an error; a clearly better one still wins."""
    rng = np.random.default_rng(0)
    one = rng.normal(0.3, 0.01, (8, 1))            # one seed, 8 starts: lower error
    many = rng.normal(1.0, 0.05, (3, 8))           # three seeds x 8 starts
    p, lo, hi = st.probability_of_improvement(one, many, reps=200)
    assert p > 0.95 and lo <= p <= hi
    with pytest.raises(ValueError, match="equal tasks"):
        st.probability_of_improvement(rng.normal(size=(3, 4)), rng.normal(size=(3, 8)), reps=200)


def test_improvement_table_and_cli_compare_each_variant_with_its_bases(tmp_path, capsys):
    """``--improvement CSV --over BASE``: P(variant better than base) per metric and evaluation; a better lever
    gets P near 1 on the RMS error (lower is better) and on success (higher is better), a worse one near 0."""
    rows = (_rows("base", 0.3, seeds=3, success=0) + _rows("better", 0.1, seeds=3, success=1)
            + _rows("worse", 0.6, seeds=3, success=0))
    table = st.improvement_table(rows, ["base"], reps=200)
    assert {r["variant"] for r in table} == {"better", "worse"}   # the base is not compared with itself
    p = {(r["variant"], r["metric"]): r["probability"] for r in table}
    assert p[("better", "rms_x_error")] == pytest.approx(1.0) and p[("worse", "rms_x_error")] == pytest.approx(0.0)
    assert p[("better", "success_rate")] == pytest.approx(1.0)
    assert p[("better", "energy")] == pytest.approx(0.5)   # the same energy: a tie
    with pytest.raises(ValueError, match="no episodes of base variant"):
        st.improvement_table(rows, ["ppo_base"], reps=200)

    path = tmp_path / "episodes.csv"
    st.write_table(rows, path, st.EPISODE_FIELDS)
    out, fig, imp = tmp_path / "stats.csv", tmp_path / "stats.png", tmp_path / "improvement.csv"
    assert stats_main([str(path), "--out", str(out), "--figure", str(fig), "--reps", "200",
                       "--improvement", str(imp), "--over", "base", "--figure-protocols", "paper"]) == 0
    with open(imp) as f:
        written = list(csv.DictReader(f))
    assert list(written[0]) == list(st.IMPROVEMENT_FIELDS) and len(written) == len(table)
    assert "[improvement] paper better over base" in capsys.readouterr().out
    # Both or neither; a figure protocol with no rows is named.
    with pytest.raises(SystemExit):
        stats_main([str(path), "--out", str(out), "--figure", str(fig), "--improvement", str(imp), "--force"])
    assert stats_main([str(path), "--out", str(tmp_path / "s2.csv"), "--figure", str(tmp_path / "f2.png"),
                       "--figure-protocols", "ablation"]) == 2
    assert "no rows of these protocols" in capsys.readouterr().err


def test_figure_metrics_are_checked_and_a_wide_span_is_drawn_on_a_log_axis(tmp_path, monkeypatch, capsys):
    from ewip_bullet.statistics import figures

    rows = _rows("near", 0.01, seeds=3) + _rows("far", 2.0, seeds=3)
    path = tmp_path / "episodes.csv"
    st.write_table(rows, path, st.EPISODE_FIELDS)
    with pytest.raises(SystemExit):
        stats_main([str(path), "--out", str(tmp_path / "s.csv"), "--figure", str(tmp_path / "f.png"),
                    "--figure-metrics", "rms", "--reps", "200"])
    assert "unknown metric(s) rms" in capsys.readouterr().err
    scales = {}
    real = figures.save_figure

    def spy(fig, p):
        for ax in fig.axes:
            scales[ax.get_title().split(" ")[0]] = ax.get_xscale()
        return real(fig, p)

    monkeypatch.setattr(figures, "save_figure", spy)
    assert stats_main([str(path), "--out", str(tmp_path / "s.csv"), "--figure", str(tmp_path / "f.png"),
                       "--figure-metrics", "rms_x_error", "success_rate", "energy", "--reps", "200"]) == 0
    assert scales == {"rms_x_error": "log", "success_rate": "linear", "energy": "linear"}


def test_probability_of_improvement_is_rlibles_metric_with_its_bootstrap():
    """The vectorized estimate is rliable's metric exactly, and its CI agrees with rliable's own bootstrap
    (different draws, so within a few hundredths)."""
    from rliable import library as rly
    from rliable import metrics

    rng = np.random.default_rng(3)
    x = rng.normal(0.0, 1.0, (3, 12))
    y = rng.normal(0.4, 1.0, (3, 12))
    y[:, 0] = x[:, 0]   # a tied task counts 1/2
    p, lo, hi = st.probability_of_improvement(x, y, higher_is_better=True, reps=2000)
    assert p == pytest.approx(metrics.probability_of_improvement(x, y), abs=1e-12)
    np.random.seed(0)
    _, interval = rly.get_interval_estimates({"p": (x, y)}, metrics.probability_of_improvement, reps=500)
    assert lo == pytest.approx(interval["p"][0], abs=0.05) and hi == pytest.approx(interval["p"][1], abs=0.05)
    with pytest.raises(ValueError, match="finite"):
        st.probability_of_improvement(np.full((2, 2), np.nan), np.zeros((2, 2)))
