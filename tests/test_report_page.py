"""`skillswitch report`: the page builds from the shipped policies, and a real browser
(Debian's chromium, headless) loads every image and video it shows and draws a page that is
not blank."""
import json
import os
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

SHIPPED = Path(__file__).resolve().parents[1] / "policies"
BROWSER = next((b for b in ("chromium", "chromium-browser") if shutil.which(b)), None)
NO_BROWSER = ("no chromium here (make test installs Debian's with apt-get as root; by hand: "
              "apt-get install -y chromium)")

# Run by the browser after the page loads: every <img> and <video> as the browser sees it, once
# each video has its metadata (or failed to load), written into the DOM that --dump-dom prints.
MEDIA_PROBE = """<script>
window.addEventListener('load', () => {
  const videos = Array.from(document.querySelectorAll('video'));
  Promise.all(videos.map(v => v.readyState >= 1 || v.error ? null
                         : new Promise(done => { v.onloadedmetadata = done; v.onerror = done; })))
    .then(() => {
      const seen = {images: Array.from(document.images).map(i => ({src: i.getAttribute('src'), width: i.naturalWidth})),
                    videos: videos.map(v => ({src: v.getAttribute('src'), readyState: v.readyState,
                                              duration: v.duration, error: v.error && v.error.code}))};
      const pre = document.createElement('pre');
      pre.id = 'media-probe';
      pre.textContent = JSON.stringify(seen);
      document.body.appendChild(pre);
    });
});
</script>"""


class _Sources(HTMLParser):
    """The src of every <img> and <video> in a page."""

    def __init__(self):
        super().__init__()
        self.images, self.videos = [], []

    def handle_starttag(self, tag, attrs):
        if tag in ("img", "video"):
            (self.images if tag == "img" else self.videos).append(dict(attrs)["src"])


def sources(page: Path) -> _Sources:
    parser = _Sources()
    parser.feed(page.read_text())
    return parser


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    done = subprocess.run([sys.executable, "-m", "skillswitch.cli", "report", "--quick", "--quiet",
                           "--policies", str(SHIPPED), "--out", str(out)], capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": "egl"}, timeout=300)
    assert done.returncode == 0, done.stderr
    return out


def chromium(*args, timeout=60):
    return subprocess.run([BROWSER, "--headless", "--no-sandbox", "--disable-gpu", "--mute-audio", *args],
                          capture_output=True, text=True, timeout=timeout)


def probe(page: Path) -> dict:
    """What the browser saw of `page`'s media: a copy of it beside it (so its relative links
    resolve alike) with MEDIA_PROBE added, read back from the rendered DOM."""
    probed = page.with_name("_probe.html")
    probed.write_text(page.read_text().replace("</body>", MEDIA_PROBE + "</body>"))
    try:
        dom = chromium("--virtual-time-budget=15000", "--dump-dom", probed.as_uri()).stdout
    finally:
        probed.unlink()
    found = re.search(r'<pre id="media-probe">(.*?)</pre>', dom, re.S)
    assert found, "the page's probe never reported: the page did not load"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


def test_report_links_only_files_it_wrote_and_says_where_numbers_come_from(report):
    page = report / "index.html"
    media = sources(page)
    assert len(media.images) >= 10 and len(media.videos) == 7   # two showcases, five experts
    for src in media.images + media.videos:
        assert not re.match(r"^[a-z]+:", src) and not src.startswith("/"), src   # relative, nothing from the network
        assert (report / src).is_file() and (report / src).stat().st_size > 0, src
    text = page.read_text()
    assert "http://" not in text and "https://" not in text
    assert "Quick build" in text and "shipped" in text and "seed 3000000" in text
    result = json.loads((report / "report.json").read_text())
    for key in ("composite", "baseline"):
        assert {"count", "falls_within_2s", "peak_jerk_mean", "speed_drop_mean"} <= set(result[key]["transitions"])
        assert sum(c["episodes"] for c in result[key]["by_bearing"]) == result[key]["episodes"]
    assert "goals_by_bearing.png" in media.images   # the two polar maps, composite | baseline


@pytest.mark.skipif(BROWSER is None, reason=NO_BROWSER)
def test_chromium_loads_every_image_and_video_and_draws_the_page(report, tmp_path):
    page = report / "index.html"
    seen = probe(page)
    media = sources(page)
    assert [i["src"] for i in seen["images"]] == media.images
    assert [v["src"] for v in seen["videos"]] == media.videos
    for image in seen["images"]:
        assert image["width"] > 0, image
    for video in seen["videos"]:
        assert video["error"] is None and video["readyState"] >= 1 and video["duration"] > 0, video
    shot = tmp_path / "page.png"
    chromium("--window-size=1280,2000", "--hide-scrollbars", f"--screenshot={shot}", page.as_uri())
    import imageio.v2 as imageio

    pixels = np.asarray(imageio.imread(shot))[..., :3]
    assert pixels.std() > 10 and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 100   # not a blank page


@pytest.mark.skipif(BROWSER is None, reason=NO_BROWSER)
def test_the_probe_sees_a_missing_image_and_a_missing_video(report, tmp_path):
    """The check above can fail: with a figure and a video gone, the browser reports both."""
    broken = tmp_path / "broken"
    shutil.copytree(report, broken)
    (broken / "multiskill" / "showcase.png").unlink()
    (broken / "baseline" / "video.mp4").unlink()
    seen = probe(broken / "index.html")
    image = next(i for i in seen["images"] if i["src"] == "multiskill/showcase.png")
    video = next(v for v in seen["videos"] if v["src"] == "baseline/video.mp4")
    assert image["width"] == 0 and (video["error"] is not None or video["readyState"] == 0)


def test_options_of_another_command_and_a_folder_without_policies_are_one_line_errors(tmp_path, capsys):
    from skillswitch.cli import main

    for argv, message in ((["report", "--run", "runs/x"], "skillswitch report: error: unrecognized arguments: --run"),
                          (["ship", "trot", "--run", "runs/x", "--seed", "3"],
                           "skillswitch ship trot: error: unrecognized arguments: --seed 3"),
                          (["ship", "trot"], "the following arguments are required: --run"),
                          (["report", "--policies", str(tmp_path), "--quiet"], "must hold the five experts"),
                          (["report", "--policies", str(SHIPPED), "--study", str(tmp_path), "--out",
                            str(tmp_path / "page"), "--quiet"], "study-summary.json is missing or corrupt")):
        try:
            code = main(argv)
        except SystemExit as exit_:   # argparse's usage errors
            code = exit_.code
        assert code == 2
        err = capsys.readouterr().err.strip()
        assert message in err and "\n" not in err, err
    assert list(tmp_path.iterdir()) == []   # a refused folder gets nothing written into it
