"""The two-wheeled terrain evaluation (``ewip eval --config eval/two_wheel_terrain.yaml``): its config checks, its
runs' judgement and the results folder it writes."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from ewip_bullet.cli.eval import main as eval_main
from ewip_bullet.evaluation.two_wheel_config import (TerrainEvalConfig, TerrainSpec, build_controllers,
                                                      load_two_wheel_config)
from ewip_bullet.evaluation.two_wheel_terrain import SUMMARY_COLUMNS, run_case, summarize
from ewip_bullet.robots.ewip2 import terrain


def _write(tmp_path, text: str):
    path = tmp_path / "terrain.yaml"
    path.write_text(text)
    return path


def test_the_shipped_config_loads():
    config = load_two_wheel_config("eval/two_wheel_terrain.yaml")
    assert isinstance(config, TerrainEvalConfig)
    assert {t.kind for t in config.terrains} == {"flat", "slope", "side_slope", "rough", "step"}


@pytest.mark.parametrize("body, message", [
    ("controllers: [{name: A, kind: lqr}]\nterrains: [{name: x, kind: lava}]\n", "kind"),
    ("controllers: [{name: A, kind: lqr}]\nterrains: [{name: x, kind: slope, angle_deg: 60}]\n", "angle_deg"),
    ("controllers: [{name: A, kind: lqr}]\nterrains: [{name: x, kind: flat}, {name: X, kind: flat}]\n",
     "distinct names"),
    ("controllers: [{name: A, kind: lqr}]\nterrains: [{name: x, kind: flat}]\nvideo_controller: B\n", "names no"),
    ("controllers: [{name: A, kind: lqr, slope: gps}]\nterrains: [{name: x, kind: flat}]\n", "slope"),
    ("controllers: [{name: A, kind: lqr}]\nterrains: []\n", "terrains"),
])
def test_bad_terrain_configs_are_refused(tmp_path, body, message):
    with pytest.raises(ValueError, match=message):
        load_two_wheel_config(_write(tmp_path, "robot: ewip2\n" + body))


def test_jump_is_refused_outside_a_terrain_evaluation(tmp_path):
    path = _write(tmp_path, "robot: ewip2\ncontrollers: [{name: A, kind: lqr, jump: true}]\npath: null\n")
    with pytest.raises(ValueError, match="jump"):
        load_two_wheel_config(path)


def test_terrain_specs_build_the_terrains():
    assert TerrainSpec("s", "slope", angle_deg=10).build(0) == terrain.Slope(math.radians(10))
    assert TerrainSpec("r", "rough", amplitude=0.01).build(3) == terrain.Rough(0.01, 0.3, 3)
    assert TerrainSpec("r", "rough").build(1) != TerrainSpec("r", "rough").build(2)   # a fresh ground per seed


def test_the_scripted_jump_climbs_the_step_and_the_lqr_alone_does_not(tmp_path):
    path = _write(tmp_path, "robot: ewip2\ncontrollers: [{name: LQR, kind: lqr}, {name: J, kind: lqr, jump: true}]\n"
                  "terrains: [{name: step, kind: step, height: 0.04, distance: 0.8}]\n"
                  "commands: {step_speed: 0.6}\nseeds: 1\n")
    config = load_two_wheel_config(path)
    plain, jumper = build_controllers(config)
    row, _ = run_case(plain, config.terrains[0], 0, config)
    assert row["success"] == 0 and row["fell"] == 0   # stopped against the step
    row, (run, ground) = run_case(jumper, config.terrains[0], 0, config, jump=True)
    assert row["success"] == 1 and isinstance(ground, terrain.Step)
    assert run.t[-1] < 6.0 - 0.5   # ended on top, before the schedule did


def test_summary_aggregates_over_seeds():
    rows = [{"controller": "A", "terrain": "t", "seed": k, "success": k % 2, "fell": 0, "rms_v": 0.1 * k,
             "rms_omega": 0.0, "rms_roll_deg": 1.0, "energy": 2.0} for k in range(4)]
    (row,) = summarize(rows, reps=200)
    assert set(SUMMARY_COLUMNS) <= set(row)
    assert row["runs"] == 4 and row["success_point"] == pytest.approx(0.5)
    assert row["success_ci_low"] <= 0.5 <= row["success_ci_high"]
    assert row["energy_point"] == pytest.approx(2.0)


def test_ewip_eval_writes_the_terrain_results(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = _write(tmp_path, "robot: ewip2\ncontrollers: [{name: LQR+IMU, kind: lqr, slope: imu}]\n"
                  "terrains: [{name: up, kind: slope, angle_deg: 8}, {name: rough, kind: rough, amplitude: 0.01}]\n"
                  "commands: {duration: 2.0}\nseeds: 2\nvideo: {fps: 5, width: 64, height: 48}\n")
    assert eval_main(["--config", str(path), "--out", "res"]) == 0
    with open(tmp_path / "res" / "runs.csv", newline="") as f:
        runs = list(csv.DictReader(f))
    assert [(r["terrain"], r["seed"]) for r in runs] == [("up", "0"), ("up", "1"), ("rough", "0"), ("rough", "1")]
    assert all(np.isfinite(float(r["rms_v"])) for r in runs)
    for name in ("summary.csv", "summary.md", "terrain_summary.png", "index.html", "videos/up.mp4",
                 "videos/rough.mp4"):
        assert (tmp_path / "res" / name).is_file(), name
    assert "rough" in (tmp_path / "res" / "index.html").read_text()
    assert eval_main(["--config", str(path), "--out", "res", "--engine", "mujoco"]) == 2   # refused, named
