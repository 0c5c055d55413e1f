"""``ewip eval``: run the paper's comparison and write metrics, figures and videos.

    ewip eval                                  # eval/paper.yaml → results/eval
    ewip eval --scenario all --seeds 5         # plus the robustness table
    ewip eval --duration 2 --no-video          # a quick look
    ewip eval --config eval/two_wheel.yaml     # the two-wheeled robot (robot: ewip2): results/two_wheel
    ewip eval --config eval/two_wheel_terrain.yaml   # ... on terrain: results/two_wheel_terrain
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

from .. import evaluation as ev
from ..evaluation.jump import jump_metrics, write_jump_table
from ..evaluation.two_wheel_config import MIN_DURATION, ROBOT as TWO_WHEEL, TerrainEvalConfig, build_controllers, \
    config_robot, load_two_wheel_config
from ..media.replay import RenderPool
from ..media.video import slugify, write_rollout_videos
from ..pages.eval_page import PAGE_NAME, write_eval_page
from ..records.folder_lock import FolderBusyError, lock_file
from ..records.manifest import files_in, foreign_files, write_manifest
from ..robots.ewip.params import EWIPParams

#: The longest --duration [s]: an hour of simulated time (the paper's trajectory lasts 10 s).
MAX_DURATION = 3600.0
#: Relative to the current directory: ``ewip eval`` runs from a checkout (or pass --config).
DEFAULT_CONFIG = Path("eval") / "paper.yaml"


def _say(msg: str) -> None:
    print(f"[ewip eval {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ewip eval", description="Compare every controller on the paper's task.")
    parser.add_argument("--config", default=str(DEFAULT_CONFIG), help="evaluation YAML (default: eval/paper.yaml; "
                        "outside a checkout, the copy the package carries, with its policies)")
    parser.add_argument("--out", default=None, help="results folder (default: results/eval; a robot: ewip2 "
                        "config: results/two_wheel, or results/two_wheel_terrain with terrains:)")
    parser.add_argument("--force", action="store_true",
                        help="replace the results already in --out (they are kept until the new ones are complete)")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many seconds of the trajectory")
    parser.add_argument("--no-video", action="store_true", help="skip the MP4 videos")
    parser.add_argument("--no-heatmaps", action="store_true", help="skip Figs. 10–11")
    parser.add_argument("--scenario", action="append", default=None,
                        help="robustness scenario (repeatable): push, noise, bob_mass±N%%, friction±N%%, or 'all' "
                             "for the config's list")
    parser.add_argument("--seeds", type=int, default=None, help="seeds per robustness scenario (with --scenario)")
    parser.add_argument("--engine", choices=("pybullet", "mujoco"), default=None,
                        help="run every rollout in this engine (default: the config's engine, else pybullet); "
                             "mujoco: the same URDF in MuJoCo, for a sim-to-sim check")
    parser.add_argument("--policy-root", default=None,
                        help="folder that relative policy paths resolve against (default: the config's "
                             "policy_root, else the current directory)")
    return parser


def _parse(argv: list[str] | None) -> argparse.Namespace:
    """The arguments, checked; outside a checkout the default config is the packaged one."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.seeds is not None and not args.scenario:
        parser.error("--seeds needs --scenario (it sets the seeds of the robustness scenarios)")
    if args.seeds is not None and args.seeds < 1:
        parser.error(f"--seeds must be at least 1, got {args.seeds}")
    if args.duration is not None and not (0 < args.duration <= MAX_DURATION):
        parser.error(f"--duration must be in (0, {MAX_DURATION:g}] s, got {args.duration}")
    if args.config == str(DEFAULT_CONFIG) and not DEFAULT_CONFIG.is_file():
        # Outside a checkout (pip install ewip-bullet): the comparison and the policies the package carries.
        bundled = Path(__file__).resolve().parents[1]
        args.config = str(bundled / "eval_configs" / "paper.yaml")
        if args.policy_root is None:
            args.policy_root = str(bundled)
        _say(f"no {DEFAULT_CONFIG} here: running the packaged comparison ({args.config})")
    return args


def _load(args: argparse.Namespace):
    """The config and its controllers; raises ValueError (or FileNotFoundError) naming what is wrong."""
    if args.scenario:  # before minutes of rollouts and videos, not after
        for name in ([] if "all" in args.scenario else args.scenario):
            ev.scenario(name)
    config = ev.load_eval_config(args.config, policy_root=args.policy_root)
    if args.engine is not None:
        if args.engine != "pybullet" and config.terrain is not None:
            raise ValueError(f"{args.config}: the step task (terrain) runs in PyBullet only, not --engine {args.engine}")
        config = dataclasses.replace(config, engine=args.engine)
    return config, ev.build_controllers(config)


def _claim_folder(final: Path):
    """Lock ``final`` and make the fresh sibling folder the run writes into; returns ``(folder, lock)``.

    The run writes into that sibling, which replaces --out only once complete: a failed or interrupted run
    leaves the earlier results whole, and a replaced run leaves no stale files behind. Raises OSError or
    FolderBusyError (the lock released) before any rollout, so that a folder that cannot be written fails now.
    """
    lock = None
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        # One ewip eval per --out (a lock beside it: the folder itself is replaced), then what a killed run left.
        lock = lock_file(final.parent / f".{final.name}{_LOCK_SUFFIX}", f"ewip eval --out {final}", remove=True,
                         subject=final)
        for stale in final.parent.glob(f"{_TEMP_PREFIX}{final.name}.*"):
            shutil.rmtree(stale, ignore_errors=True)
        return Path(tempfile.mkdtemp(prefix=f"{_TEMP_PREFIX}{final.name}.", dir=final.parent)), lock
    except BaseException:
        if lock is not None:
            lock.release()
        raise


def _load_two_wheel(args: argparse.Namespace):
    """A ``robot: ewip2`` config and its controllers; the planar-only flags are refused, naming them."""
    for flag, given in (("--scenario", args.scenario), ("--seeds", args.seeds), ("--policy-root", args.policy_root)):
        if given is not None:
            raise ValueError(f"{flag} is for the planar robot's evaluation, not {args.config} (robot: {TWO_WHEEL})")
    if args.duration is not None and args.duration < MIN_DURATION:
        raise ValueError(f"--duration must be at least {MIN_DURATION:g} s for {args.config}, got {args.duration:g}")
    config = load_two_wheel_config(args.config)
    if isinstance(config, TerrainEvalConfig):
        for flag, given in (("--engine", args.engine), ("--duration", args.duration)):
            if given is not None:
                raise ValueError(f"{flag} is not for a terrain evaluation ({args.config}: terrain is PyBullet's, "
                                 f"and its runs are judged whole)")
    elif args.engine is not None:
        config = dataclasses.replace(config, engine=args.engine)
    return config, build_controllers(config)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    two_wheel = config_robot(args.config) == TWO_WHEEL
    try:
        config, controllers = _load_two_wheel(args) if two_wheel else _load(args)
    except (FileNotFoundError, ValueError) as err:
        print(f"ewip eval: {err}", file=sys.stderr)
        return 2
    if args.out is None:
        args.out = ("results/eval" if not two_wheel else
                    "results/two_wheel_terrain" if isinstance(config, TerrainEvalConfig) else "results/two_wheel")
    final, problem = _results_folder(args.out, args.force)
    if problem:
        print(f"ewip eval: {problem}", file=sys.stderr)
        return 2
    try:
        out, lock = _claim_folder(final)
    except (OSError, FolderBusyError) as err:
        busy = isinstance(err, FolderBusyError)
        print(f"ewip eval: {err if busy else f'cannot write the results folder {final}: {err.strerror or err}'}",
              file=sys.stderr)
        return 2
    signal.signal(signal.SIGTERM, _terminate)   # a kill (SIGTERM) cleans up as Ctrl-C does
    params = EWIPParams()
    start = time.perf_counter()
    videos = config.video.enabled and not args.no_video
    try:
        with contextlib.ExitStack() as stack:
            pool = None
            if two_wheel:
                rc = _run_two_wheel(args, config, controllers, out)
            else:
                if videos:  # its workers start while the rollouts run
                    pool = stack.enter_context(RenderPool(config.video.workers)).start()
                rc = _run(args, config, controllers, out, params, start, pool)
        if rc == 0:
            write_manifest(out, MARKER, files_in(out), {"config": str(Path(args.config).resolve()),
                                                        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
            _replace_folder(out, final)
            _say(f"done in {time.perf_counter() - start:.0f} s; results in {final}; open {final / PAGE_NAME}")
        return rc
    finally:
        shutil.rmtree(out, ignore_errors=True)
        lock.release()


#: Where a run writes until it is complete (a hidden sibling of --out), the file that marks a results
#: folder as ``ewip eval``'s and lists the files it wrote (``--force`` replaces a folder holding only
#: those), and the lock beside --out that one run at a time holds.
_TEMP_PREFIX = ".ewip-eval-"
MARKER = ".ewip_eval"
_LOCK_SUFFIX = ".ewip-eval.lock"


def _terminate(signum, frame):
    raise KeyboardInterrupt


def _results_folder(out: str, force: bool) -> tuple[Path, str]:
    """``--out`` as an absolute path, and what forbids writing there (empty: nothing)."""
    given = Path(out)
    if given.is_symlink():
        return given, f"--out {given} is a link; give the folder it leads to ({given.resolve()})"
    final = given.resolve()
    if final.exists() and not final.is_dir():
        return final, f"--out {given} is a file, not a folder"
    for parent in final.parents:
        if parent.exists() and not parent.is_dir():
            return final, f"cannot write the results folder {given}: {parent} is a file, not a folder"
    cwd = Path.cwd().resolve()
    if final == cwd or final in cwd.parents:   # it would be replaced, the current folder with it
        return final, f"--out {given} is (or holds) the current folder; give a results folder of its own"
    if final.is_dir() and any(final.iterdir()):
        if not force:
            return final, f"{given} holds earlier results; pass --force to replace them, or another --out"
        foreign = foreign_files(final, MARKER)
        if foreign is None:
            return final, (f"{given} holds files that are not ewip eval results (no {MARKER} listing the files "
                           "ewip eval wrote there); refusing to replace it, even with --force: remove it yourself "
                           "or give another --out")
        if foreign:
            return final, (f"{given} holds files ewip eval did not write ({', '.join(foreign[:5])}"
                           f"{', ...' if len(foreign) > 5 else ''}); --force replaces only its own results: move "
                           "them out, or give another --out")
    return final, ""


def _replace_folder(new: Path, final: Path) -> None:
    """Put the complete folder ``new`` at ``final``, removing what was there only after."""
    old = None
    if final.exists():
        old = final.with_name(f"{_TEMP_PREFIX}{final.name}.old-{os.getpid()}")
        final.rename(old)
    new.rename(final)
    final.chmod(0o755)  # mkdtemp's folders are private
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _run_two_wheel(args, config, controllers, out: Path) -> int:
    if isinstance(config, TerrainEvalConfig):
        from ..evaluation import two_wheel_terrain  # on use, as two_wheel: the 3D model and the controllers

        print(two_wheel_terrain.evaluate(config, controllers, out, args.config, video=not args.no_video, say=_say))
        return 0
    from ..evaluation import two_wheel  # on use: it imports the 3D model and the controllers (sympy, CVXPY)

    print(two_wheel.evaluate(config, controllers, out, args.config, duration=args.duration,
                             video=not args.no_video, say=_say))
    return 0


def _run(args, config, controllers, out: Path, params: EWIPParams, start: float, pool) -> int:
    n = len(controllers)
    counter = iter(range(1, n + 1))
    if config.engine != "pybullet":
        _say(f"engine: {config.engine} (the same URDF; every rollout and robustness scenario runs there)")
    logs = ev.compare(controllers, config.trajectory, params, config.physics_dt, duration=args.duration,
                      progress=lambda name: _say(f"rollout {next(counter)}/{n}: {name}"), terrain=config.terrain,
                      backend=config.engine)
    (out / "logs").mkdir(exist_ok=True)
    for log in logs:
        log.save(out / "logs" / f"{slugify(log.controller_name).lower()}.npz")  # the videos' file-safe names
    rows = [ev.metrics(log) for log in logs]  # a fall is judged against the goal, not where it fell
    table = ev.write_metrics(rows, out)
    if config.terrain is not None:  # EWIP-Jump-v0: did each climb the step?
        print(write_jump_table([jump_metrics(log, config.terrain) for log in logs], out))
    _say("figures 7–9")
    ev.plot_paper_figures(logs, out)

    if config.heatmaps.enabled and not args.no_heatmaps:
        pair, reference = ev.heatmap_lineup(config, controllers, rows)
        if pair:
            _say(f"figures 10–11: torque maps of {', '.join(c.name for c in pair)}")
            _, scores = ev.torque_heatmaps(pair, config.heatmaps, out, params, reference=reference)
            if scores:
                print(ev.write_similarity(scores, out))

    if pool is not None:
        v = config.video
        total_frames = sum(int(round((log.t[-1] - log.t[0]) * v.fps)) for log in logs)
        _say(f"rendering {total_frames} frames at {v.width}×{v.height}, {v.fps:g} fps, {v.workers} workers")
        last = [0.0]

        def progress(done: int, total: int) -> None:
            if time.perf_counter() - last[0] > 5 or done == total:
                last[0] = time.perf_counter()
                _say(f"  video frames {done}/{total}")

        (out / "videos").mkdir(exist_ok=True)
        result = write_rollout_videos(out / "videos", params,
                                      [(log.controller_name, log.t, log.state, log.reference[:, 0]) for log in logs],
                                      fps=v.fps, width=v.width, height=v.height, pool=pool, progress=progress,
                                      terrain=config.terrain)
        _say(f"videos ({result.codec}) written")

    spec = None
    if args.scenario:
        names = list(config.robustness.scenarios) if "all" in args.scenario else args.scenario
        spec = ev.RobustnessSpec(**{**{f: getattr(config.robustness, f) for f in
                                       ("push_impulse", "push_time", "seeds")},
                                    "scenarios": tuple(names),
                                    **({"seeds": args.seeds} if args.seeds is not None else {})})
        try:
            for name in spec.scenarios:
                ev.scenario(name)
        except ValueError as err:
            print(f"ewip eval: {err}", file=sys.stderr)
            return 2
        robust = ev.robustness(controllers, spec, config.trajectory, params, config.physics_dt,
                               progress=lambda s: _say(f"robustness {s}"), backend=config.engine)
        print(ev.write_robustness(robust, out))

    write_eval_page(out, config, args.config, duration=args.duration, robustness=spec)
    print()
    print(table)
    return 0
