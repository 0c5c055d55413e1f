"""Statistics over seeds: IQM, stratified bootstrap CIs, probability of improvement, the stats CLI."""

import csv

import numpy as np
import pytest

from ewip_bullet import statistics as st


def _rows(variant, rms, seeds=5, episodes=4, success=1):
    rng = np.random.default_rng(hash(variant) % 2**32)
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
    assert st.main([str(path), "--out", str(out), "--figure", str(fig), "--reps", "200"]) == 0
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
    assert st.main([str(tmp_path / "none.csv")]) == 2
    assert "none.csv" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("variant,seed\nA,0\n")
    assert st.main([str(bad)]) == 2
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
