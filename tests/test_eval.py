"""The evaluation pipeline on a short trajectory: metrics, figures, videos, error paths."""

import csv
from pathlib import Path

import numpy as np
import pytest

from ewip_bullet import evaluation as ev
from ewip_bullet.cli.eval import main as eval_main
from ewip_bullet.evaluation.two_wheel_config import config_robot
from ewip_bullet.runner import EpisodeLog

POLICY = Path(__file__).resolve().parent.parent / "policies" / "ppo_eh"
SHORT = f"""
trajectory: {{hold: 0.3, move: 0.8, distance: 0.3}}
controllers:
  - {{name: MPC, kind: mpc}}
  - {{name: MPC (paper), kind: mpc, options: {{preview: false}}}}
  - {{name: LQR, kind: lqr}}
  - {{name: PPO-EH, kind: policy, path: {POLICY}}}
video: {{fps: 30, width: 320, height: 240, workers: 1}}
heatmaps: {{grid: 3}}
robustness: {{seeds: 1}}
"""


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("eval")
    config = root / "short.yaml"
    config.write_text(SHORT)
    out = root / "out"
    assert eval_main(["--config", str(config), "--out", str(out), "--scenario", "push"]) == 0
    return out


def test_writes_metrics_for_every_controller(results):
    with open(results / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["controller"] for r in rows] == ["MPC", "MPC (paper)", "LQR", "PPO-EH"]
    # Without preview the MPC reacts to the reference only once it moves, so it lags behind.
    assert float(rows[1]["rms_x_error"]) > 1.5 * float(rows[0]["rms_x_error"])
    for r in rows[:3]:  # the model-based controllers track this short move
        assert r["fell"] == "False"
        assert float(r["final_x_error"]) < 0.1
    assert all(float(r["compute_median_ms"]) > 0 for r in rows)
    assert "| MPC |" in (results / "metrics.md").read_text()


def test_writes_the_papers_figures(results):
    for name in ("fig7_states.png", "fig8_torque.png", "fig9_power.png",
                 "fig10_torque_x_theta.png", "fig11_torque_thetadot_theta.png"):
        assert (results / name).stat().st_size > 10_000, name


def test_torque_maps_pair_the_policy_with_the_mpc(results):
    import matplotlib.image

    image = matplotlib.image.imread(results / "fig10_torque_x_theta.png")
    assert image.shape[1] > 1.5 * image.shape[0]  # two panels side by side: the RL policy and the MPC
    with open(results / "torque_map_similarity.csv") as f:
        scores = list(csv.DictReader(f))
    # The map is compared with the MPC as the paper ran it (no preview).
    assert {r["reference"] for r in scores} == {"MPC (paper)"} and {r["figure"] for r in scores} == {"10", "11"}
    assert all(-1 <= float(r["correlation"]) <= 1 and float(r["rms_difference"]) >= 0 for r in scores)


def test_videos_decode_to_the_expected_frames(results):
    import cv2
    duration = 0.3 + 0.8 + 0.3
    for name in ("MPC.mp4", "MPC_paper.mp4", "LQR.mp4", "PPO-EH.mp4", "side_by_side.mp4"):  # names made file-safe
        cap = cv2.VideoCapture(str(results / "videos" / name))
        assert cap.isOpened(), name
        frames, shape = 0, None
        while True:
            ok, frame = cap.read()
            if not ok:
                break
            frames, shape = frames + 1, frame.shape
        cap.release()
        assert frames == round(duration * 30), (name, frames)
        if name != "side_by_side.mp4":
            assert shape == (240, 320, 3)


def test_robustness_table(results):
    text = (results / "robustness.md").read_text()
    assert "| push | MPC | 1 |" in text and "| push | LQR | 1 |" in text


def test_a_push_changes_the_run():
    from ewip_bullet.controllers import LQRController
    from ewip_bullet.trajectory import paper_trajectory

    traj = paper_trajectory(hold=0.5, move=1.0, distance=0.5)
    spec = ev.RobustnessSpec(seeds=1, scenarios=("nominal", "push"), push_impulse=0.04)
    nominal, pushed = ev.robustness([LQRController(traj)], spec, traj)
    assert pushed["rms_x_error_mean"] > nominal["rms_x_error_mean"] + 1e-3
    with pytest.raises(ValueError, match="push_time"):
        ev.robustness([LQRController(traj)], ev.RobustnessSpec(scenarios=("push",), push_time=5.0), traj)


def test_metrics_of_a_known_log():
    t = np.arange(0, 1.01, 0.01)
    state = np.zeros((len(t), 10))
    state[:, 0] = np.minimum(t, 0.5)  # arrives at 0.5 m at t = 0.5 s
    state[:, 8] = 10.0
    ref = np.column_stack([np.full(len(t), 0.5), np.full(len(t), 0.1)])
    action = np.column_stack([np.full(len(t), 0.2), np.full(len(t), -1.0)])
    log = EpisodeLog(t, state, ref, action, np.full(len(t), 1e-3), controller_name="toy", control_dt=0.01)
    m = ev.metrics(log)
    assert m["final_x_error"] == pytest.approx(0.0)
    assert m["settle_time"] == pytest.approx(0.45, abs=0.011)  # first time within 5 cm and staying there
    assert m["wheel_energy"] == pytest.approx(0.2 * 10.0 * 1.0, rel=1e-6)
    assert m["peak_tau"] == pytest.approx(0.2) and m["peak_f_in"] == pytest.approx(1.0)
    assert m["compute_median_ms"] == pytest.approx(1.0)


def test_missing_policy_is_a_clear_error(tmp_path, capsys):
    config = tmp_path / "c.yaml"
    config.write_text("controllers:\n  - {name: Gone, kind: policy, path: no/such/policy}\n")
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "o")]) == 2
    assert "no/such/policy" in capsys.readouterr().err


def test_config_errors_name_the_problem(tmp_path, capsys):
    assert eval_main(["--config", str(tmp_path / "missing.yaml")]) == 2
    assert "missing.yaml" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("controllers:\n  - {name: M, kind: mpc}\nvidoe: {}\n")
    assert eval_main(["--config", str(bad)]) == 2
    assert "vidoe" in capsys.readouterr().err
    bad.write_text("controllers:\n  - {name: M, kind: pid}\n")
    assert eval_main(["--config", str(bad)]) == 2
    assert "pid" in capsys.readouterr().err
    with pytest.raises(ValueError, match="scenario"):
        ev.scenario("earthquake")


@pytest.mark.parametrize("text, field", [
    ("video: {fps: 'thirty'}", "video.fps"),
    ("video: {enabled: 'no'}", "video.enabled"),
    ("heatmaps: {grid: 2.5}", "heatmaps.grid"),
    ("heatmaps: {controllers: [Nope]}", "heatmaps.controllers"),
    ("heatmaps: {theta_range: [0.3, -0.3]}", "heatmaps.theta_range"),
    ("robustness: {seeds: 0}", "robustness.seeds"),
    ("robustness: {scenarios: [quake]}", "quake"),
    ("physics_dt: fast", "physics_dt"),
])
def test_config_types_are_checked(tmp_path, text, field):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"controllers:\n  - {{name: M, kind: mpc}}\n{text}\n")
    with pytest.raises(ValueError, match=field.replace("(", "\\(").replace("[", "\\[")):
        ev.load_eval_config(bad)


def test_controller_options(tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("controllers:\n  - {name: M, kind: mpc, options: {preview: false}}\n")
    (mpc,) = ev.build_controllers(ev.load_eval_config(cfg))
    assert mpc.preview is False and mpc.name == "M"
    cfg.write_text("controllers:\n  - {name: M, kind: mpc, options: {previwe: false}}\n")
    with pytest.raises(ValueError, match="previwe"):
        ev.load_eval_config(cfg)
    cfg.write_text("controllers:\n  - {name: M, kind: lqr, path: x}\n")
    with pytest.raises(ValueError, match="path"):
        ev.load_eval_config(cfg)


def test_relative_policy_paths(tmp_path, monkeypatch):
    repo = Path(__file__).resolve().parent.parent
    copy = tmp_path / "elsewhere" / "paper.yaml"
    copy.parent.mkdir()
    copy.write_text((repo / "eval" / "paper.yaml").read_text())
    monkeypatch.chdir(repo)  # a copy placed anywhere, run from the repository root
    spec = [c for c in ev.load_eval_config(copy).controllers if c.kind == "policy"][0]
    assert Path(spec.path) == repo / "policies" / "ddpg"
    monkeypatch.chdir(tmp_path)  # from another folder, with --policy-root
    spec = [c for c in ev.load_eval_config(copy, policy_root=repo).controllers if c.kind == "policy"][0]
    assert Path(spec.path) == repo / "policies" / "ddpg"
    copy.write_text("policy_root: ../policies_here\ncontrollers:\n  - {name: P, kind: policy, path: p}\n")
    assert Path(ev.load_eval_config(copy).controllers[0].path) == tmp_path / "policies_here" / "p"


@pytest.mark.parametrize("args, message", [
    (["--seeds", "3"], "--scenario"),
    (["--scenario", "push", "--seeds", "0"], "at least 1"),
])
def test_cli_rejects_meaningless_flags(args, message, capsys):
    with pytest.raises(SystemExit) as exc:
        eval_main(args)
    assert exc.value.code == 2 and message in capsys.readouterr().err


def test_outside_a_checkout_the_packaged_comparison_runs(tmp_path, monkeypatch):
    """`pip install ewip-bullet` then `ewip eval` anywhere: the package carries eval/paper.yaml and the policies."""
    import ewip_bullet

    package = Path(ewip_bullet.__file__).resolve().parent
    assert (package / "eval_configs" / "paper.yaml").is_file()
    assert (package / "policies" / "ppo_eh" / "policy.json").is_file()
    monkeypatch.chdir(tmp_path)
    assert eval_main(["--duration", "0.3", "--no-video", "--no-heatmaps", "--out", "r"]) == 0
    with open(tmp_path / "r" / "metrics.csv") as f:
        assert {r["controller"] for r in csv.DictReader(f)} >= {"MPC (paper)", "LQR", "PPO-EH"}


@pytest.mark.parametrize("name", sorted(p.name for p in (Path(__file__).resolve().parents[1] / "eval").glob("*.yaml")
                                         if config_robot(p) is None))   # (robot: ewip2: test_two_wheel_eval.py)
def test_every_shipped_eval_config_builds_its_controllers(name):
    """eval/*.yaml (the paper's line-up, the baselines, the tracking policies) load, and every controller
    they name, shipped policies included, is built."""
    from ewip_bullet.evaluation.config import build_controllers, load_eval_config

    repo = Path(__file__).resolve().parents[1]
    config = load_eval_config(repo / "eval" / name, policy_root=repo)
    controllers = build_controllers(config, config.trajectory)
    assert [c.name for c in controllers] == [spec.name for spec in config.controllers] and controllers


def test_earlier_results_are_replaced_only_with_force_and_only_once_complete(tmp_path, capsys, monkeypatch):
    config = tmp_path / "lqr.yaml"
    config.write_text("trajectory: {hold: 0.2, move: 0.4, distance: 0.2}\ncontrollers:\n  - {name: LQR, kind: lqr}\n"
                      "video: {enabled: false}\nheatmaps: {enabled: false}\n")
    out = tmp_path / "out"
    assert eval_main(["--config", str(config), "--out", str(out)]) == 0
    first = (out / "metrics.csv").read_bytes()
    (out / "notes.txt").write_text("mine")   # a file of the user's, or of an earlier line-up

    assert eval_main(["--config", str(config), "--out", str(out)]) == 2   # refused, nothing touched
    assert "--force" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine" and (out / "metrics.csv").read_bytes() == first
    assert eval_main(["--config", str(config), "--out", str(out), "--force"]) == 2   # not ewip eval's file
    assert "did not write (notes.txt)" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "mine" and (out / "metrics.csv").read_bytes() == first
    (out / "notes.txt").unlink()

    def broken(*args, **kwargs):
        raise RuntimeError("the figures broke")

    with monkeypatch.context() as m:   # a run that fails half-way leaves the earlier results whole
        m.setattr(ev, "plot_paper_figures", broken)
        with pytest.raises(RuntimeError, match="figures broke"):
            eval_main(["--config", str(config), "--out", str(out), "--force"])
    assert (out / "metrics.csv").read_bytes() == first

    config.write_text(config.read_text().replace("name: LQR", "name: LQR again"))
    assert eval_main(["--config", str(config), "--out", str(out), "--force"]) == 0
    assert "LQR again" in (out / "metrics.csv").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lqr.yaml", "out"]   # no temporary folders left
    (tmp_path / "file").write_text("")
    assert eval_main(["--config", str(config), "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
