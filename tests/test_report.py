"""report.html of compare and sweep: what the page holds, its links relative to the folder,
the sweep's heatmaps and climbing-limit curves, and the page checked in a real browser
(Chromium through Playwright): no console error, every image loaded, every video playable
for its run's duration, every link resolving; it keeps a screenshot of the first screen."""

import html.parser
import shutil
from pathlib import Path
from urllib.parse import unquote, urlparse

import cli_runner
import pytest

from rover_sim.studies import compare

SMALL_CAMERA = ["--set", "camera.width=640", "--set", "camera.height=360"]
STUDY = """
scenarios = ["step_carpet"]
controllers = ["fixed"]
seeds = 1
keep = "none"
[grid]
"terrain.height" = [0.04, 0.06]
"ground.friction" = [0.6, 1.1]
"""


cli = cli_runner.run


class Links(html.parser.HTMLParser):
    """Every src and href of a page."""

    def __init__(self):
        super().__init__()
        self.urls: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.urls += [v for k, v in attrs if k in ("src", "href")]


def links(page: Path) -> list[str]:
    parser = Links()
    parser.feed(page.read_text())
    return parser.urls


@pytest.fixture(scope="module")
def comparison(tmp_path_factory) -> Path:
    """Two controllers, two seeds of two simulated seconds, the first seeds filmed."""
    out = tmp_path_factory.mktemp("compare") / "out"
    p = cli(
        "compare",
        "step_carpet",
        "--controllers",
        "fixed,smac",
        "--seeds",
        "2",
        "--video",
        "--out",
        str(out),
        "--set",
        "duration=2",
        *SMALL_CAMERA,
    )
    assert p.returncode == 0, p.stderr
    assert "report: " in p.stdout
    return out


@pytest.fixture(scope="module")
def swept(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("sweep")
    (folder / "study.toml").write_text(STUDY)
    out = folder / "out"
    p = cli("sweep", str(folder / "study.toml"), "--out", str(out), "--set", "duration=1", "--plot")
    assert p.returncode == 0, p.stderr
    return out


def test_comparison_page_links_only_files_of_its_folder(comparison):
    page = comparison / "report.html"
    text = page.read_text()
    urls = links(page)
    assert urls and not any(urlparse(u).scheme or u.startswith("/") for u in urls if u[0] != "#")
    files = [unquote(u) for u in urls if not u.startswith("#")]
    assert all((comparison / f).is_file() for f in files), [
        f for f in files if not (comparison / f).is_file()
    ]
    assert "figures/step_carpet/forest.png" in files and "figures/step_carpet/seeds.png" in files
    videos = [f for f in files if f.endswith("video.mp4")]
    assert videos == [
        "runs/step_carpet/fixed_seed0/video.mp4",
        "runs/step_carpet/smac_seed0/video.mp4",
    ]
    assert "fig7_wheel_speeds.png" in text and "fig3_beliefs.png" in text
    # Provenance, the table's intervals and the paired differences.
    assert "code_hash" in text and "mujoco" in text and "compare step_carpet" in text
    assert "smac − fixed" in text and "slip distance (m)" in text
    assert "No run failed" in text


def test_sweep_page_has_heatmaps_limit_curves_and_smallest_friction(swept):
    limits = (swept / "limits.md").read_text()
    assert "Smallest ground.friction (–) crossed" in limits
    assert "Largest terrain.height (m) crossed" in limits
    figures = swept / "figures" / "step_carpet"
    assert (figures / "heatmap_terrain.height__ground.friction.png").is_file()
    assert {"limit_terrain.height.png", "limit_ground.friction.png"} <= {
        p.name for p in figures.iterdir()
    }
    files = [unquote(u) for u in links(swept / "report.html") if not u.startswith("#")]
    assert "figures/step_carpet/heatmap_terrain.height__ground.friction.png" in files
    assert all((swept / f).is_file() for f in files)


def test_grid_key_units_come_from_the_scenario_fields():
    assert compare.key_heading("terrain.height") == "terrain.height (m)"
    assert compare.key_heading("rover.drive.current_limit") == "rover.drive.current_limit (A)"
    assert compare.key_heading("ground.friction") == "ground.friction (–)"


def _chromium() -> str:
    """Debian's chromium (make browser installs it), or skip saying why."""
    pytest.importorskip("playwright.sync_api", reason="playwright is not installed (dev extra)")
    path = shutil.which("chromium")
    if path is None:
        pytest.skip("chromium is not installed (make browser needs root and apt-get)")
    return path


def test_report_in_a_real_browser(comparison):
    """Chromium opens the page from disk: no console error, every image decoded, each video
    playable (readyState >= 2) for its run's simulated time within a frame, every link a
    file of the folder; a screenshot of the first screen is kept beside the page."""
    from playwright.sync_api import sync_playwright

    executable = _chromium()
    page_path = comparison / "report.html"
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            errors = []
            page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            page.on("pageerror", lambda e: errors.append(str(e)))
            page.goto(page_path.as_uri(), wait_until="load")
            page.wait_for_function(
                "[...document.querySelectorAll('video')].every(v => v.readyState >= 2)",
                timeout=20_000,
            )
            images = page.eval_on_selector_all(
                "img", "els => els.map(e => [e.getAttribute('src'), e.complete, e.naturalWidth])"
            )
            videos = page.eval_on_selector_all(
                "video",
                "els => els.map(e => [e.getAttribute('src'), e.readyState, e.duration,"
                " Number(e.dataset.duration)])",
            )
            hrefs = page.eval_on_selector_all("a[href]", "els => els.map(e => e.href)")
            page.screenshot(path=str(comparison / "report_screenshot.png"))
        finally:
            browser.close()
    assert errors == []
    assert len(images) >= 4 and all(ok and width > 0 for _, ok, width in images), images
    assert len(videos) == 2
    fps = 25.0
    for src, state, duration, run in videos:
        assert state >= 2, src
        assert abs(duration - run) <= 1.5 / fps, (src, duration, run)
    targets = [Path(unquote(urlparse(h).path)) for h in hrefs if urlparse(h).fragment == ""]
    assert targets and all(t.is_file() for t in targets), [t for t in targets if not t.is_file()]
    anchors = [urlparse(h).fragment for h in hrefs if urlparse(h).fragment]
    assert all(f'id="{a}"' in page_path.read_text() for a in anchors)
    assert (comparison / "report_screenshot.png").stat().st_size > 10_000
