"""The two-wheeled robot's evaluation (``ewip eval --config eval/two_wheel.yaml``): a short run writes the metrics,
logs, figures and page; a bad config is refused naming the key; results are replaced only with --force.

The first test derives the 3D model (about 10 s of CPU, once per process); the others reuse it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from ewip_bullet.cli.eval import main as eval_main
from ewip_bullet.evaluation.two_wheel_config import FAMILIES, build_controllers, load_two_wheel_config

ROOT = Path(__file__).resolve().parents[1]
SHORT = ("robot: ewip2\ncontrollers:\n  - {name: LQR, kind: lqr}\nsuite: [hold, turn_in_place]\n"
         "path: {size: 1.0, speed: 0.4}\nvideo: {enabled: false}\n")


def _config(tmp_path: Path, text: str = SHORT) -> Path:
    path = tmp_path / "two_wheel.yaml"
    path.write_text(text)
    return path


def test_a_short_run_writes_metrics_logs_figures_and_page(tmp_path):
    out = tmp_path / "out"
    assert eval_main(["--config", str(_config(tmp_path)), "--duration", "1.2", "--no-video", "--out", str(out)]) == 0
    with open(out / "metrics.csv", newline="") as f:
        rows = {(r["controller"], r["run"]): r for r in csv.DictReader(f)}
    assert set(rows) == {("LQR", "hold"), ("LQR", "turn_in_place"), ("LQR", "suite"), ("LQR", "path")}
    path = rows["LQR", "path"]
    assert float(path["duration"]) == pytest.approx(1.2) and path["falls"] == "0"
    assert 0 <= float(path["cross_track_rms"]) < 0.05 and float(path["energy"]) > 0
    assert float(rows["LQR", "hold"]["rms_v"]) < 1e-6   # standing still, nothing to follow
    assert rows["LQR", "hold"]["cross_track_rms"] == "nan"   # no path on a command family
    for name in ("metrics.md", "index.html", "lqr_suite.png", "lqr_path.png", "path_xy.png",
                 "logs/lqr_hold.csv", "logs/lqr_turn_in_place.csv", "logs/lqr_path.csv"):
        assert (out / name).is_file(), name
    assert not (out / "videos").exists()   # --no-video
    with open(out / "logs" / "lqr_path.csv", newline="") as f:
        log = list(csv.DictReader(f))
    assert len(log) == 120 and {"t", "x", "y", "v_cmd", "omega", "tau_l", "act_time"} <= set(log[0])



def test_the_engine_flag_runs_the_same_evaluation_in_mujoco(tmp_path):
    out = tmp_path / "out"
    config = _config(tmp_path, SHORT.replace("[hold, turn_in_place]", "[turn_in_place]"))
    assert eval_main(["--config", str(config), "--engine", "mujoco", "--duration", "1.2", "--no-video",
                      "--out", str(out)]) == 0
    with open(out / "metrics.csv", newline="") as f:
        rows = {r["run"]: r for r in csv.DictReader(f)}
    assert set(rows) == {"turn_in_place", "suite", "path"} and all(r["falls"] == "0" for r in rows.values())
    assert 0 < float(rows["turn_in_place"]["rms_omega"]) < 0.2   # the 1 rad/s step at 1 s, followed
    assert "in mujoco" in (out / "index.html").read_text()

@pytest.mark.parametrize("text, message", [
    (SHORT + "paths: {}\n", "unknown key"),
    (SHORT.replace("speed: 0.4", "speed: 2"), "path.speed"),
    (SHORT.replace("kind: lqr", "kind: pid"), "kind"),
    (SHORT.replace("[hold, turn_in_place]", "[hold, loop]"), "loop"),
    (SHORT.replace("kind: lqr}", "kind: lqr, options: {horizon: 3}}"), "horizon"),
])
def test_a_bad_config_is_refused_naming_the_key(tmp_path, capsys, text, message):
    out = tmp_path / "out"
    assert eval_main(["--config", str(_config(tmp_path, text)), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "two_wheel.yaml" in err
    assert not out.exists()


def test_planar_flags_are_refused(tmp_path, capsys):
    assert eval_main(["--config", str(_config(tmp_path)), "--scenario", "push", "--out", str(tmp_path / "o")]) == 2
    assert "--scenario" in capsys.readouterr().err


def test_results_are_replaced_only_with_force(tmp_path, capsys):
    config, out = _config(tmp_path, SHORT.replace("suite: [hold, turn_in_place]", "suite: []")), tmp_path / "out"
    args = ["--config", str(config), "--duration", "0.3", "--no-video", "--out", str(out)]
    assert eval_main(args) == 0
    first = (out / "metrics.csv").read_bytes()
    assert eval_main(args) == 2 and "--force" in capsys.readouterr().err
    assert (out / "metrics.csv").read_bytes() == first
    (out / "notes.txt").write_text("mine")
    assert eval_main(args + ["--force"]) == 2 and "did not write (notes.txt)" in capsys.readouterr().err
    (out / "notes.txt").unlink()
    assert eval_main(args + ["--force"]) == 0 and (out / "metrics.csv").is_file()


def test_the_shipped_config_loads_and_builds_its_controllers():
    config = load_two_wheel_config(ROOT / "eval" / "two_wheel.yaml")
    assert config.robot == "ewip2" and config.suite == FAMILIES and config.path is not None
    assert (ROOT / "ewip_bullet" / "eval_configs" / "two_wheel.yaml").read_text() == \
        (ROOT / "eval" / "two_wheel.yaml").read_text()   # the packaged copy
    controllers = build_controllers(config)
    assert [c.name for c in controllers] == [s.name for s in config.controllers] == ["LQR", "MPC", "PPO-EH"]
