"""The self-contained HTML report: structure without a browser, then in headless Chromium."""

from __future__ import annotations

import base64
import json
import re
import shutil
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from zgtool.report.assess import assess_log
from zgtool.constants import G0
from zgtool.io import FlightLog
from zgtool.io.flightlog import ACC
from zgtool.report.html import render_html, write_html
from zgtool.report.result import ReportResult

FIGURES_PER_FLIGHT = 5
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
needs_browser = pytest.mark.skipif(CHROMIUM is None, reason="headless chromium is not installed")
PHONE = (412, 915)          # CSS pixels of a common phone screen


def _flight(rng, coast_s=5.0, name="flight.csv") -> FlightLog:
    fs = 250.0
    t = np.arange(0, 8 + coast_s, 1 / fs)
    lev = np.select([t < 1, t < 3, t < 3 + coast_s, t < 5 + coast_s], [1.0, 2.0, 0.0, 3.0], 1.0)
    ch = {a: 0.0039 * np.sqrt(fs / 2) * rng.standard_normal(t.size) for a in ACC}
    ch["acc_z_mps2"] = ch["acc_z_mps2"] - G0 * lev
    return FlightLog(t, ch, None, source=name)


def _png_size(data: bytes) -> tuple[int, int]:
    # PNG: 8-byte signature, then the IHDR chunk with width and height (ISO/IEC 15948, 11.2.2).
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


@pytest.fixture(scope="module")
def single_html(tmp_path_factory) -> Path:
    rng = np.random.default_rng(7)
    res = ReportResult((assess_log(_flight(rng), threshold_g=1e-2),))
    path = tmp_path_factory.mktemp("html") / "report.html"
    write_html(res, path)
    return path


@pytest.fixture(scope="module")
def compare_html(tmp_path_factory) -> Path:
    rng = np.random.default_rng(8)
    res = ReportResult(tuple(assess_log(_flight(rng, c, f"f{c}.csv"), threshold_g=1e-2) for c in (4.8, 5.2)))
    path = tmp_path_factory.mktemp("html") / "compare.html"
    write_html(res, path)
    return path


def test_html_is_self_contained_with_decodable_figures(single_html):
    text = single_html.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>")
    assert '<meta name="viewport" content="width=device-width, initial-scale=1">' in text
    srcs = re.findall(r'<img [^>]*src="([^"]+)"', text)
    assert len(srcs) == FIGURES_PER_FLIGHT
    for src in srcs:
        assert src.startswith("data:image/png;base64,")
        w, h = _png_size(base64.b64decode(src.split(",", 1)[1]))
        assert 300 < w < 1500 and 200 < h < 1200
    # Nothing fetched from anywhere: no external URL, stylesheet link or script.
    assert not re.search(r"(src|href)=\"(?!data:)", text) and "<script" not in text and "<link" not in text
    assert "PASS (4 s at 0.01 g)" in text and "FAIL (5 s at 0.01 g)" in text
    assert "SSP 41000" in text


def test_html_comparison_table(compare_html):
    text = compare_html.read_text(encoding="utf-8")
    assert "Flights side by side" in text and "median" in text
    assert len(re.findall(r"<img ", text)) == 2 + 2 * FIGURES_PER_FLIGHT


def test_levels_under_the_noise_floor_are_not_claimed(rng):
    # Pure reference-IMU noise (true 0 g): in-window RMS lies under the 1.5e-3 g floor.
    fs = 250.0
    t = np.arange(0, 20, 1 / fs)
    acc = 0.0039 * np.sqrt(fs / 2) * rng.standard_normal((t.size, 3))
    a = assess_log(FlightLog(t, {n: acc[:, i] for i, n in enumerate(ACC)}, None, source="noise"),
                   threshold_g=0.01, required_s=4.0)
    text = render_html(ReportResult((a,)))
    assert a.score.inside["level"]["mean_g"] < a.score.noise_floor_g
    assert f"below noise floor {a.score.noise_floor_g:.2g} g" in text


# --------------------------------------------------------------------------- in a real browser

_CHECK = """<script>
window.__zgErrors = [];
window.addEventListener('error', function (e) { window.__zgErrors.push(String(e.message || e.type)); }, true);
window.addEventListener('load', function () {
  var imgs = Array.prototype.slice.call(document.images);
  var res = {n: imgs.length, decoded: imgs.filter(function (i) { return i.complete && i.naturalWidth > 0; }).length,
             shown: imgs.filter(function (i) { return i.getBoundingClientRect().width > 0; }).length,
             errors: window.__zgErrors, scrollWidth: document.documentElement.scrollWidth,
             innerWidth: window.innerWidth};
  if (window.parent !== window) { window.parent.postMessage(JSON.stringify(res), '*'); }
});
</script>"""

# Headless Chromium will not make a window narrower than 500 px for --dump-dom, so the report
# is loaded in an iframe of phone width (its own viewport: media queries apply) and reports back.
_FRAME = """<!DOCTYPE html><html><head><meta charset="utf-8"></head><body style="margin:0">
<iframe src="{src}" style="width:{w}px;height:{h}px;border:0"></iframe>
<script>window.addEventListener('message', function (e) {{
  var pre = document.createElement('pre'); pre.id = 'zgcheck'; pre.textContent = e.data;
  document.body.appendChild(pre); }});</script></body></html>"""


def _chromium(*args, window=PHONE, timeout=90) -> subprocess.CompletedProcess:
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--hide-scrollbars", "--no-first-run", f"--window-size={window[0]},{window[1]}", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def _browser_check(html_path: Path, tmp_path: Path) -> dict:
    probe = tmp_path / ("probe_" + html_path.name)
    probe.write_text(html_path.read_text(encoding="utf-8").replace("<head>", "<head>" + _CHECK, 1), encoding="utf-8")
    frame = tmp_path / ("frame_" + html_path.name)
    frame.write_text(_FRAME.format(src=probe.name, w=PHONE[0], h=PHONE[1]), encoding="utf-8")
    out = _chromium("--virtual-time-budget=15000", "--dump-dom", frame.as_uri(), window=(800, 1000))
    m = re.search(r'<pre id="zgcheck">(.*?)</pre>', out.stdout, re.S)
    assert m, f"no check marker in the DOM; chromium said: {out.stderr[-500:]}"
    return json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))


@pytest.mark.browser
@needs_browser
@pytest.mark.parametrize("which, n_img", [("single", FIGURES_PER_FLIGHT), ("compare", 2 + 2 * FIGURES_PER_FLIGHT)])
def test_report_loads_in_chromium_with_every_figure(which, n_img, single_html, compare_html, tmp_path):
    res = _browser_check(single_html if which == "single" else compare_html, tmp_path)
    assert res["errors"] == []
    assert res["n"] == n_img and res["decoded"] == n_img and res["shown"] == n_img
    # Readable on a phone: nothing wider than the 412-px viewport (tables scroll inside a box).
    assert res["innerWidth"] == PHONE[0] and res["scrollWidth"] <= res["innerWidth"]


@pytest.mark.browser
@needs_browser
def test_report_screenshot_on_a_phone(single_html, tmp_path):
    import matplotlib.image as mpimg

    shot = tmp_path / "shot.png"
    out = _chromium("--virtual-time-budget=15000", f"--screenshot={shot}", single_html.as_uri())
    assert shot.is_file(), out.stderr[-500:]
    img = mpimg.imread(shot)
    # headless Chromium sizes screenshots to the window in CSS pixels (device scale factor 1)
    assert img.shape[1] == PHONE[0] and img.shape[0] == PHONE[1]
    grey = img[..., :3].mean(axis=2)
    # A rendered page, not a blank one: dark text on white plus the coloured verdict boxes.
    assert grey.min() < 0.3 and grey.max() > 0.95 and (grey < 0.9).mean() > 0.02


@pytest.mark.browser
@needs_browser
def test_browser_probe_detects_a_broken_figure_and_overflow(tmp_path):
    # Negative control for the probe above: a truncated PNG and a 900-px-wide box must show.
    truncated = base64.b64encode(b"\x89PNG\r\n\x1a\n" + b"\x00" * 20).decode()
    bad = tmp_path / "bad.html"
    bad.write_text('<!DOCTYPE html><html><head><meta name="viewport" content="width=device-width, '
                   f'initial-scale=1"></head><body><img src="data:image/png;base64,{truncated}">'
                   '<div style="width:900px">wide</div></body></html>', encoding="utf-8")
    res = _browser_check(bad, tmp_path)
    assert res["n"] == 1 and res["decoded"] == 0
    assert res["scrollWidth"] > res["innerWidth"] == PHONE[0]
