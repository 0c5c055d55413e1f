"""Learning curves over seeds (ewip_bullet.statistics.curves, ``ewip curves``): collected from a study folder,
aggregated per env step, summarised per pair and drawn. Small fake runs only: seconds, no training."""

import csv
import json

import pytest

from ewip_bullet.cli.curves import main as curves_main
from ewip_bullet.statistics import curves as cv

EVAL_COLUMNS = ("timesteps", "episodes", "wall_s", "return", "length", "fell", "final_error_x", "tracking_rms_x",
                "success")


def _study(root, variants, seeds=4, steps=(100, 200, 300), status="finished"):
    """A study folder of fake runs: variant -> return offset; the return grows with the steps and the seed."""
    for variant, offset in variants.items():
        for s in range(seeds):
            run = root / variant / f"seed_{s}"
            run.mkdir(parents=True)
            (run / "run.json").write_text(json.dumps({"status": status}))
            with open(run / "evaluations.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(EVAL_COLUMNS)
                for k, t in enumerate(steps):
                    ret = offset + k + s
                    w.writerow([t, 10 * k, 1.5 * k, ret, 200, 0, 0.05, 1.0 / (1 + ret), int(ret > 3)])
    return root


def test_curves_are_the_iqm_per_step_and_the_summary_compares_pairs(tmp_path):
    rows = cv.collect_evaluations(_study(tmp_path / "study", {"a": 0.0, "b": 10.0}))
    assert len(rows) == 2 * 4 * 3 and {r["variant"] for r in rows} == {"a", "b"}
    curves = cv.learning_curves(rows, reps=200)
    (point,) = [c for c in curves if (c["variant"], c["metric"], c["timesteps"]) == ("a", "return", 200)]
    # seeds 0..3 give 1, 2, 3, 4: the IQM drops the outer quartiles, the mean of 2 and 3
    assert point["iqm"] == pytest.approx(2.5) and point["ci_low"] <= 2.5 <= point["ci_high"] and point["n_seeds"] == 4
    (rate,) = [c for c in curves if (c["variant"], c["metric"], c["timesteps"]) == ("a", "success", 300)]
    assert rate["iqm"] == pytest.approx(0.5)  # returns 2..5: two of four over 3; a rate is the mean
    (smooth,) = [c for c in cv.learning_curves(rows, ["return"], reps=200, window=2)
                 if (c["variant"], c["timesteps"]) == ("a", 200)]
    assert smooth["iqm"] == pytest.approx(2.0) and smooth["window"] == 2  # seeds' means of k = 0, 1: 0.5 .. 3.5
    with pytest.raises(ValueError, match="window"):
        cv.learning_curves(rows, reps=200, window=0)
    summary = cv.curve_summary(rows, [("a", "b")], reps=200)
    (better,) = [r for r in summary if (r["variant"], r["metric"], r["statistic"]) == ("b", "return", "final")]
    assert better["p_better"] == pytest.approx(1.0) and better["points_apart"] == better["points"] == 3
    (rms,) = [r for r in summary if (r["variant"], r["metric"], r["statistic"]) == ("b", "tracking_rms_x", "curve_mean")]
    assert rms["p_better"] == pytest.approx(1.0)  # lower is better for the error
    with pytest.raises(ValueError, match="no evaluations of variant"):
        cv.curve_summary(rows, [("a", "c")], reps=200)


def test_unfinished_runs_are_left_out_and_a_table_is_checked(tmp_path):
    root = _study(tmp_path / "study", {"a": 0.0})
    _study(root, {"b": 0.0}, status="running")
    assert {r["variant"] for r in cv.collect_evaluations(root)} == {"a"}
    bad = tmp_path / "bad.csv"
    bad.write_text("variant,seed,timesteps\na,0,100\n")
    with pytest.raises(ValueError, match="missing column"):
        cv.read_evaluations(bad)


def test_cli_collects_draws_and_refuses_to_overwrite(tmp_path, capsys):
    root = _study(tmp_path / "study", {"a_sb3": 0.0, "a_jax": 0.5})
    table, out, summary, fig = (tmp_path / n for n in ("evals.csv", "curves.csv", "summary.csv", "curves.png"))
    argv = [str(table), "--collect", str(root), "--pair", "a_sb3:a_jax", "--out", str(out), "--summary", str(summary),
            "--figure", str(fig), "--reps", "200"]
    assert curves_main(argv) == 0
    assert fig.stat().st_size > 0 and len(cv.read_evaluations(table)) == 24
    with open(out, newline="") as f:
        assert len(list(csv.DictReader(f))) == 2 * 3 * 3
    assert "P(better than a_sb3)" in capsys.readouterr().out
    assert curves_main(argv) == 2 and "--force" in capsys.readouterr().err


def _velocity_study(root, variants, seeds=3, steps=(100, 200)):
    """Fake runs of the two-wheeled velocity task: its evaluations.csv columns (robots/ewip2/learning.py)."""
    from ewip_bullet.robots.ewip2.learning import EVAL_FIELDS

    for variant, offset in variants.items():
        for s in range(seeds):
            run = root / variant / f"seed_{s}"
            run.mkdir(parents=True)
            (run / "run.json").write_text(json.dumps({"status": "finished"}))
            with open(run / "evaluations.csv", "w", newline="") as f:
                w = csv.writer(f)
                w.writerow(EVAL_FIELDS)
                for k, t in enumerate(steps):
                    w.writerow([t, 10 * k, 1.0 * k, offset + k + s, 800, 0, 0.3 / (1 + offset + k), 0.1, 0.01, 0])
    return root


def test_curves_of_the_velocity_task_use_its_columns(tmp_path):
    root = _velocity_study(tmp_path / "study", {"ppo": 0.0, "sac": 5.0})
    rows = cv.collect_evaluations(root)
    assert cv.default_metrics(rows) == ["return", "rms_v", "success"]
    table, out, fig = tmp_path / "evals.csv", tmp_path / "curves.csv", tmp_path / "curves.png"
    assert curves_main([str(table), "--collect", str(root), "--pair", "ppo:sac", "--out", str(out),
                        "--figure", str(fig), "--reps", "200"]) == 0
    with open(out, newline="") as f:
        assert {r["metric"] for r in csv.DictReader(f)} == {"return", "rms_v", "success"}
    with pytest.raises(ValueError, match="the table's metrics are"):
        cv.learning_curves(rows, ["tracking_rms_x"], reps=200)
    _study(root, {"planar": 0.0}, seeds=1)   # another task's runs in the same folder
    with pytest.raises(ValueError, match="one task"):
        cv.collect_evaluations(root)
