"""The results pages: what ``ewip eval``, ``ewip stats --page`` and ``ewip tune`` write, and each page
loaded in a real headless Chromium (Debian's ``chromium`` driven by Playwright): every video plays
(decoded frames, its duration) in step with the grid, every figure loads, the tables sort, the
console shows no error and nothing is requested outside the page's folder.

The browser tests skip, saying why, where Playwright or Chromium is missing (``scripts/setup.sh``
installs both). ``EWIP_PAGE=results/eval/index.html`` checks that page too, and
``EWIP_PAGE_SCREENSHOT=docs/img/eval_page.png`` keeps its screenshot (the README's).
"""

from __future__ import annotations

import contextlib
import csv
import html.parser
import io
import os
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest

from ewip_bullet.cli.eval import main as eval_main
from ewip_bullet.cli.stats import main as stats_main

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "policies" / "ppo_eh"
#: Two controllers on a 1.4 s move, small frames: the page of every eval in a few seconds.
SMALL = f"""
trajectory: {{hold: 0.3, move: 0.8, distance: 0.3}}
controllers:
  - {{name: LQR, kind: lqr}}
  - {{name: PPO-EH, kind: policy, path: {POLICY}}}
video: {{fps: 30, width: 320, height: 240, workers: 1}}
heatmaps: {{enabled: false}}
robustness: {{seeds: 1}}
"""
CHROMIUM = Path(os.environ.get("EWIP_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium")


def _once(tmp_path_factory, name: str, make) -> Path:
    """A folder made by ``make(folder)`` once per session, shared by the xdist workers."""
    from filelock import FileLock

    folder = tmp_path_factory.getbasetemp().parent / name
    with FileLock(f"{folder}.lock"):
        if not (folder / "done").exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            make(folder)
            (folder / "done").touch()
    return folder


def _small_eval(root: Path) -> None:
    (root / "small.yaml").write_text(SMALL)
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert eval_main(["--config", str(root / "small.yaml"), "--out", str(root / "out"), "--scenario", "push"]) == 0
    (root / "printed.txt").write_text(printed.getvalue())


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    root = _once(tmp_path_factory, "eval_page", _small_eval)
    return root / "out", (root / "printed.txt").read_text()


class _Links(html.parser.HTMLParser):
    """Every URL a page names (src, href), and its tables' header rows."""

    def __init__(self):
        super().__init__()
        self.urls, self.tags = [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        self.urls += [v for k, v in attrs if k in ("src", "href") and v]


def _links(page: Path) -> _Links:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


# ----------------------------------------------------------------------------- the pages' content

def test_eval_names_its_page_on_the_last_line(eval_run):
    out, printed = eval_run
    assert (out / "index.html").is_file()
    assert printed.strip().splitlines()[-1].endswith(f"open {out / 'index.html'}")


def test_the_eval_page_links_only_files_of_its_folder(eval_run):
    out, _ = eval_run
    links = _links(out / "index.html")
    files = [u for u in links.urls if not u.startswith("#")]
    assert files, "the page links no figure or video"
    for url in files:
        assert not urlparse(url).scheme and not url.startswith("/"), url   # relative: nothing from outside
        assert (out / unquote(url)).resolve().is_relative_to(out.resolve()) and (out / unquote(url)).is_file(), url
    assert set(files) >= {"videos/side_by_side.mp4", "videos/LQR.mp4", "videos/PPO-EH.mp4", "fig7_states.png",
                          "fig8_torque.png", "fig9_power.png"}
    assert files.index("videos/side_by_side.mp4") < files.index("videos/LQR.mp4") < files.index("videos/PPO-EH.mp4")


def test_the_eval_page_shows_the_tables_and_the_configuration(eval_run):
    out, _ = eval_run
    text = (out / "index.html").read_text()
    for heading in ("Metrics", "Videos", "Robustness", "Figures", "Configuration"):
        assert f"<h2>{heading}</h2>" in text, heading
    assert "RMS x error [m]" in text and "∫|τ φ̇| dt [J]" in text          # the metrics' units
    assert "push; seeds 0–0" in text and "small.yaml" in text               # what ran
    assert "ppo" in text and ">9<" in text                                  # the policy's algorithm and seed
    assert os.path.getsize(out / "index.html") < 200_000


def test_a_jump_eval_gets_the_same_page_with_the_step(tmp_path):
    (tmp_path / "jump.yaml").write_text("trajectory: {hold: 0.3, move: 0.8, distance: 0.3}\n"
                                        "terrain: {height: 0.03, edge_x: 0.2}\n"
                                        "controllers:\n  - {name: LQR + jump, kind: jump}\n  - {name: LQR, kind: lqr}\n"
                                        "heatmaps: {enabled: false}\n")
    with contextlib.redirect_stdout(io.StringIO()):
        assert eval_main(["--config", str(tmp_path / "jump.yaml"), "--out", str(tmp_path / "out"), "--no-video"]) == 0
    text = (tmp_path / "out" / "index.html").read_text()
    for heading in ("Metrics", "The step", "Figures", "Configuration"):
        assert f"<h2>{heading}</h2>" in text, heading
    assert "<video" not in text and "a step 3 cm high at x = 0.2 m" in text and "peak wheel clearance [cm]" in text


def test_a_page_for_a_folder_without_results_is_refused(tmp_path):
    from ewip_bullet.evaluation import load_eval_config
    from ewip_bullet.pages import write_eval_page

    (tmp_path / "small.yaml").write_text(SMALL)
    config = load_eval_config(tmp_path / "small.yaml")
    with pytest.raises(FileNotFoundError, match="holds no metrics.csv"):
        write_eval_page(tmp_path, config, tmp_path / "small.yaml")


def test_a_malformed_table_is_named(tmp_path):
    from ewip_bullet.pages.layout import markdown_table

    with pytest.raises(ValueError, match="robustness.md: line 3 has 1 cells for 2 columns"):
        markdown_table("| a | b |\n|---|---|\n| 1 |\n", "robustness.md")
    with pytest.raises(ValueError, match="not a Markdown pipe table"):
        markdown_table("a, b\n1, 2\n", "x.md")
    assert markdown_table("| a \\| b | c |\n|---|---|\n| 1 | 2 |", "t") == (["a | b", "c"], [["1", "2"]])


def _stats(out: Path) -> None:
    episodes = ROOT / "docs" / "data" / "tracking_episodes.csv"
    lqr = ROOT / "docs" / "data" / "tracking_lqr_episodes.csv"
    with contextlib.redirect_stdout(io.StringIO()) as printed:
        assert stats_main([str(episodes), str(lqr), "--out", str(out / "stats.csv"), "--figure", str(out / "stats.png"),
                           "--reps", "200", "--page", str(out / "stats.html")]) == 0
    (out / "printed.txt").write_text(printed.getvalue())


@pytest.fixture(scope="module")
def stats_page(tmp_path_factory):
    out = _once(tmp_path_factory, "stats_page", _stats)
    return out, (out / "printed.txt").read_text()


def test_stats_writes_its_page_with_the_figure_and_every_row(stats_page):
    out, printed = stats_page
    assert printed.strip().splitlines()[-1] == f"[stats] page: {out / 'stats.html'}"
    text = (out / "stats.html").read_text()
    with open(out / "stats.csv") as f:
        rows = list(csv.DictReader(f))
    assert text.count("<tr>") == len(rows) + 1 and "rms_x_error [m]" in text
    assert 'src="stats.png"' in text


def test_stats_refuses_a_page_that_is_not_html(tmp_path, capsys):
    with pytest.raises(SystemExit):
        stats_main([str(ROOT / "docs" / "data" / "tracking_episodes.csv"), "--page", str(tmp_path / "page.txt")])
    assert "--page must name an .html file" in capsys.readouterr().err


@pytest.fixture(scope="module")
def tune_page(tmp_path_factory):
    import yaml

    from ewip_bullet.experiments.trials import write_trials
    from ewip_bullet.experiments.tune_spec import load_tune
    from ewip_bullet.experiments.tune_report import write_report

    root = tmp_path_factory.mktemp("tune_page")
    (root / "space.yaml").write_text(yaml.safe_dump({"ppo": {"learning_rate": {"log_uniform": [1e-4, 1e-3]},
                                                             "n_epochs": {"choice": [1, 2]}}}))
    config = ROOT / "train" / "configs" / "ppo_eh_tuned_fast.yaml"
    (root / "tune.yaml").write_text(yaml.safe_dump({"name": "small", "trials": 3, "variants": {
        "ppo_eh": {"config": str(config), "space": "space.yaml"}}}))
    tune = load_tune(root / "tune.yaml", root / "out")
    tune.out.mkdir()
    rows = [{"variant": "ppo_eh", "trial": i, "status": status, "run_dir": f"ppo_eh/{i}", "env_steps": 1000,
             "score": score, "success": 1.0 if score > 0 else 0.0, "rms_x_error": 0.1, "judged": status == "complete",
             "minutes": 1.0, "settings": {"learning_rate": lr, "n_epochs": epochs}, "results": [(1000, score)]}
            for i, (status, score, lr, epochs) in enumerate([("complete", 0.4, 3e-4, "1"), ("pruned", -1.1, 1e-4, "2"),
                                                            ("complete", 0.8, 6e-4, "2")])]
    write_trials(tune.out / "trials.csv", rows)
    summary, figures, page = write_report(tune)
    return page


def test_tune_writes_its_page_with_the_winning_settings(tune_page):
    text = tune_page.read_text()
    assert tune_page.name == "index.html" and 'src="ppo_eh.png"' in text
    assert "The winning settings: trial 2, score 0.8" in text and "0.0006" in text


# ----------------------------------------------------------------------------- in a real browser

@pytest.fixture(scope="module")
def chromium():
    """Headless Chromium, or a skip saying what is missing."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("Playwright is not installed (pip install -e '.[test]'; scripts/setup.sh does it)")
    if not CHROMIUM.is_file():
        pytest.skip(f"no Chromium at {CHROMIUM} (Debian: apt-get install chromium; scripts/setup.sh does it as "
                    "root; or set EWIP_CHROMIUM)")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM))
        yield browser
        browser.close()


_PLAY = """async (lead_time) => {
  const videos = [...document.querySelectorAll("video")];
  const wait = (v, event, ms) => new Promise(done => {
    const t = setTimeout(done, ms); v.addEventListener(event, () => { clearTimeout(t); done(); }, {once: true}); });
  await Promise.all(videos.map(v => v.readyState >= 1 ? null : wait(v, "loadedmetadata", 10000)));
  const lead = videos[0];
  await lead.play();
  await new Promise(done => setTimeout(done, lead_time));
  const step = videos.map(v => [v.currentTime, Math.min(lead.currentTime, v.duration), v.paused, v.ended]);
  if (!lead.ended) await wait(lead, "ended", 1000 * lead.duration + 20000);
  await Promise.all(videos.map(v => v.ended ? null : wait(v, "ended", 5000)));   // the rest a moment behind
  return {step, videos: videos.map(v => { const q = v.getVideoPlaybackQuality();
    return {src: v.getAttribute("src"), error: v.error && v.error.message, duration: v.duration, width: v.videoWidth,
            frames: q.totalVideoFrames, dropped: q.droppedVideoFrames, ended: v.ended, time: v.currentTime}; })};
}"""


def _frames(path: Path) -> tuple[int, float]:
    import av

    with av.open(str(path)) as c:
        s = c.streams.video[0]
        return s.frames, float(s.average_rate)


def check_page(browser, page: Path, screenshot: Path | None = None) -> dict:
    """Load ``page`` in ``browser`` and look at it: console errors, requests outside its folder, figures,
    every sortable column sorted up then down, every video played in step with the first to its end."""
    folder = page.parent.resolve()
    errors, outside = [], []

    def route(r):
        url = urlparse(r.request.url)
        if url.scheme == "file" and Path(unquote(url.path)).resolve().is_relative_to(folder):
            return r.continue_()
        outside.append(r.request.url)
        return r.abort()

    ctx = browser.new_context(viewport={"width": 1360, "height": 1000})
    try:
        ctx.route("**/*", route)
        tab = ctx.new_page()
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(page.resolve().as_uri(), wait_until="load")
        images = tab.evaluate("[...document.images].map(i => [i.getAttribute('src').slice(0, 60), i.complete, "
                              "i.naturalWidth])")
        column = "(t, col) => [...t.tBodies[0].rows].map(r => r.cells[col].dataset.sort ?? r.cells[col].textContent.trim())"
        sorts = {}
        tables = tab.locator("table.sortable")
        for i in range(tables.count()):
            heads = tables.nth(i).locator("thead th")
            for col in range(heads.count()):
                heads.nth(col).click()
                up = tables.nth(i).evaluate(column, col)
                heads.nth(col).click()
                sorts[(i, col)] = (up, tables.nth(i).evaluate(column, col))
        played = tab.evaluate(_PLAY, 700) if tab.locator("video").count() else {"step": [], "videos": []}
        if screenshot is not None:   # the page as it opens, its videos half-way
            tab.reload(wait_until="load")
            tab.evaluate("() => { const v = document.querySelector('video'); if (v) v.currentTime = v.duration / 2; }")
            tab.wait_for_timeout(1500)
            tab.evaluate("window.scrollTo(0, 0)")
            tab.screenshot(path=str(screenshot))
    finally:
        ctx.close()
    return {"errors": errors, "outside": outside, "images": images, "sorts": sorts, **played}


def _sorted_as_the_page_sorts(cells: list[str]) -> list[str]:
    blanks = [c for c in cells if c == ""]
    rest = [c for c in cells if c != ""]
    try:
        return sorted(rest, key=float) + blanks
    except ValueError:
        return sorted(rest) + blanks


def _assert_page_works(page: Path, seen: dict, videos: int) -> None:
    assert seen["errors"] == [], seen["errors"]
    assert seen["outside"] == [], seen["outside"]
    assert seen["images"] and all(ok and width > 0 for _, ok, width in seen["images"]), seen["images"]
    assert seen["sorts"]
    for (table, col), (up, down) in seen["sorts"].items():
        assert up == _sorted_as_the_page_sorts(up), (table, col, up)
        assert down == [c for c in up if c][::-1] + [c for c in up if not c], (table, col, down)
    assert len(seen["videos"]) == videos
    for v in seen["videos"]:
        frames, fps = _frames(page.parent / v["src"])
        assert v["error"] is None and v["width"] > 0, v
        assert abs(v["duration"] - frames / fps) <= 1.5 / fps, (v, frames)     # its whole length
        assert v["ended"] and v["frames"] - v["dropped"] >= 0.5 * frames, (v, frames)   # decoded, to the end
    for time, lead_time, paused, ended in seen["step"][1:]:
        assert abs(time - lead_time) < 0.3 and (not paused or ended), seen["step"]   # in step with the grid


def test_the_eval_page_works_in_chromium(chromium, eval_run, tmp_path):
    out, _ = eval_run
    seen = check_page(chromium, out / "index.html", tmp_path / "page.png")
    print(_report(out / "index.html", seen))
    _assert_page_works(out / "index.html", seen, videos=3)
    assert (tmp_path / "page.png").stat().st_size > 10_000


def test_the_stats_and_tune_pages_work_in_chromium(chromium, stats_page, tune_page):
    for page in (stats_page[0] / "stats.html", tune_page):
        seen = check_page(chromium, page)
        print(_report(page, seen))
        _assert_page_works(page, seen, videos=0)


@pytest.mark.skipif(not os.environ.get("EWIP_PAGE"), reason="EWIP_PAGE names no page of a full ewip eval to check")
def test_a_full_eval_page_works_in_chromium(chromium):
    page = Path(os.environ["EWIP_PAGE"])
    shot = os.environ.get("EWIP_PAGE_SCREENSHOT")
    seen = check_page(chromium, page, Path(shot) if shot else None)
    print(_report(page, seen))
    _assert_page_works(page, seen, videos=len(list((page.parent / "videos").glob("*.mp4"))))
    size = page.stat().st_size + sum((page.parent / src).stat().st_size for src, _, _ in seen["images"])
    print(f"{page}: {size / 1e6:.2f} MB without the videos")
    assert size <= 2e6


def _report(page: Path, seen: dict) -> str:
    lines = [f"{page}: {len(seen['images'])} figures loaded, {len(seen['sorts'])} columns sorted both ways, "
             f"{len(seen['errors'])} console errors, {len(seen['outside'])} requests outside its folder"]
    lines += [f"  {v['src']}: {v['duration']:.2f} s, {v['frames'] - v['dropped']} of {v['frames']} frames decoded, "
              f"ended {v['ended']}" for v in seen["videos"]]
    return "\n".join(lines)
