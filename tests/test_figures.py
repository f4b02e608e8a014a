"""Figures: built without pyplot or a backend choice, returned as matplotlib Figures with every
axis labelled with its unit, saved atomically by suffix."""

from __future__ import annotations

import ast
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from matplotlib.category import UnitData
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine

import zgtool
from zgtool.constants import G0
from zgtool.errors import ZgtoolError
from zgtool.figures import figure_png, new_figure, save_figure
from zgtool.io.flightlog import ACC, SERVO_CMD, FlightLog

PACKAGE = Path(zgtool.__file__).parent
UNIT = re.compile(r"\([^()]+\)")            # "altitude (m)", "coherence (unitless)"


# ------------------------------------------------------------------ no pyplot, no backend choice

def backend_violations(source: str) -> list[str]:
    """Every `import matplotlib.pyplot` (any spelling) and every `matplotlib.use(...)` call in
    ``source``, at module level or inside functions."""
    tree = ast.parse(source)
    aliases, found = set(), []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name == "matplotlib.pyplot" or a.name.startswith("matplotlib.pyplot."):
                    found.append(f"line {node.lineno}: import {a.name}")
                if a.name == "matplotlib":
                    aliases.add(a.asname or "matplotlib")
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = {a.name for a in node.names}
            if node.module.startswith("matplotlib.pyplot") or (node.module == "matplotlib" and "pyplot" in names):
                found.append(f"line {node.lineno}: from {node.module} import pyplot")
            if node.module == "matplotlib" and "use" in names:
                found.append(f"line {node.lineno}: from matplotlib import use")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "use"
                and isinstance(node.func.value, ast.Name) and node.func.value.id in aliases):
            found.append(f"line {node.lineno}: {node.func.value.id}.use(...)")
    return found


def test_the_checker_finds_every_spelling():
    bad = ("import matplotlib\nmatplotlib.use('Agg')\n"
           "def f():\n    import matplotlib.pyplot as plt\n    from matplotlib import pyplot\n"
           "    import matplotlib as mpl\n    mpl.use('pdf')\n    from matplotlib.pyplot import subplots\n")
    assert len(backend_violations(bad)) == 5
    good = "import matplotlib\nfrom matplotlib.figure import Figure\nx = {}.use if False else None\n"
    assert backend_violations(good) == []


def test_no_pyplot_and_no_backend_choice_anywhere_in_the_package():
    modules = sorted(PACKAGE.rglob("*.py"))
    assert len(modules) > 50                            # the whole package was walked
    found = {str(p.relative_to(PACKAGE)): v for p in modules if (v := backend_violations(p.read_text()))}
    assert found == {}


def _import_in_subprocess(statement: str) -> list[str]:
    """Run ``statement`` in a fresh interpreter whose backend is "svg" (as a notebook's stands in
    for: it exists headless and is not Agg, so a module that chose Agg would show); print
    [modules imported, backend afterwards, whether pyplot got imported]."""
    code = ("import importlib, pkgutil, sys, matplotlib, zgtool\n" + statement +
            "\nprint(len(names), matplotlib.get_backend(), 'matplotlib.pyplot' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], check=False, env={**os.environ, "MPLBACKEND": "svg"},
                         capture_output=True, text=True, timeout=300, cwd=PACKAGE.parent)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()


FIGURE_MODULES = ("zgtool.figures", "zgtool.sim.plot", "zgtool.sim.run", "zgtool.sim.montecarlo", "zgtool.report.plots",
                  "zgtool.report.html", "zgtool.diagnosis.plots", "zgtool.diagnosis.html", "zgtool.sysid.servo_plot",
                  "zgtool.sysid.thrust_plot", "zgtool.sizing.plot")


def test_figure_modules_keep_the_backend_and_never_import_pyplot():
    # pyplot keeps a global registry of figures and picks a backend on first use; none of
    # zgtool's own figure modules loads it (python-control, imported by `zgtool tune` only, does)
    count, backend, pyplot = _import_in_subprocess(f"names = {FIGURE_MODULES!r}\n"
                                                   "for n in names:\n    importlib.import_module(n)")
    assert int(count) == len(FIGURE_MODULES) and backend == "svg" and pyplot == "False"


@pytest.mark.slow
def test_importing_every_module_keeps_the_notebooks_backend():
    count, backend, _ = _import_in_subprocess(
        "names = [m.name for m in pkgutil.walk_packages(zgtool.__path__, 'zgtool.') if m.name != 'zgtool.__main__']\n"
        "for n in names:\n    importlib.import_module(n)")
    assert int(count) > 50 and backend == "svg"


# ------------------------------------------------------------------------------ saving

def _small_figure() -> Figure:
    fig = new_figure(3, 2)
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    return fig


def test_save_figure_writes_the_suffix_format_atomically(tmp_path):
    fig = _small_figure()
    assert save_figure(fig, tmp_path / "a.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert save_figure(fig, tmp_path / "a.svg").read_text().lstrip().startswith("<?xml")
    assert save_figure(fig, tmp_path / "a.pdf").read_bytes()[:5] == b"%PDF-"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.pdf", "a.png", "a.svg"]   # no temporaries left
    assert figure_png(fig)[:8] == b"\x89PNG\r\n\x1a\n"


def test_unknown_suffix_is_refused_in_one_line_naming_the_file(tmp_path):
    with pytest.raises(ZgtoolError) as err:
        save_figure(_small_figure(), tmp_path / "fig.jpgx")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{tmp_path / 'fig.jpgx'}: unknown figure format '.jpgx'")
    assert "png" in msg and "svg" in msg
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------- every figure labelled with units

def assert_labelled(fig) -> None:
    """A Figure with constrained layout, or with fixed margins (no layout engine) that hold its
    text (``assert_fits``); every axes' y label names a unit in parentheses, and its x axis has
    one too, or shares the x axis with an axes that has (a categorical x axis, e.g. exit
    statuses, has none to name)."""
    assert isinstance(fig, Figure)
    if fig.get_layout_engine() is None:
        assert_fits(fig)
    else:
        assert isinstance(fig.get_layout_engine(), ConstrainedLayoutEngine)
    assert fig.axes
    for ax in fig.axes:
        assert UNIT.search(ax.get_ylabel()), f"y label without unit: {ax.get_ylabel()!r} ({ax.get_title()!r})"
        if ax.get_label() == "<colorbar>" or isinstance(ax.xaxis.get_units(), UnitData):
            continue                                    # a colour scale, or named categories on x
        xlabels = [a.get_xlabel() for a in ax.get_shared_x_axes().get_siblings(ax)]
        assert any(UNIT.search(x) for x in xlabels), f"x label without unit: {xlabels} ({ax.get_title()!r})"


def _text_boxes(fig, renderer) -> list[tuple[object, str, object]]:
    """(owner, what, pixel bbox) of the text drawn: each axis' tick labels and label (as
    matplotlib bounds what it draws of that axis), each axes' titles and legend, and the
    figure's legends and suptitle (owner: the axes, or the figure)."""
    boxes = []
    for ax in fig.axes:
        for name, axis in (("x axis", ax.xaxis), ("y axis", ax.yaxis)):
            box = axis.get_tightbbox(renderer)
            if box is not None and box.width > 0 and box.height > 0:
                boxes.append((ax, f"{name} of {ax.get_label() or ax.get_title() or ax.get_ylabel()!r}", box))
        for t in (ax.title, ax._left_title, ax._right_title):
            if t.get_visible() and t.get_text():
                boxes.append((ax, f"title {t.get_text()!r}", t.get_window_extent(renderer)))
        if ax.get_legend() is not None:
            boxes.append((ax, f"legend of {ax.get_ylabel()!r}", ax.get_legend().get_window_extent(renderer)))
    for legend in fig.legends:
        boxes.append((fig, "figure legend", legend.get_window_extent(renderer)))
    if fig._suptitle is not None and fig._suptitle.get_text():
        boxes.append((fig, "suptitle", fig._suptitle.get_window_extent(renderer)))
    return boxes


def assert_fits(fig) -> None:
    """What fixed margins must guarantee, checked on the drawn figure: no text reaches past the
    canvas (a clipped label), and no text of one axes (or of the figure) overlaps text of
    another or another axes' plotting area (a legend run into the panel below, a title over the
    tick labels above). Tolerance: one pixel, matplotlib's rounding of text extents."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    canvas = fig.bbox
    boxes = _text_boxes(fig, renderer)
    for owner, what, box in boxes:
        assert (box.x0 >= canvas.x0 - 1 and box.y0 >= canvas.y0 - 1 and box.x1 <= canvas.x1 + 1
                and box.y1 <= canvas.y1 + 1), f"{what} leaves the canvas: {box} not in {canvas}"
    shrunk = [(b.x0 + 1, b.y0 + 1, b.x1 - 1, b.y1 - 1) for _, _, b in boxes]
    for i, (owner, what, _) in enumerate(boxes):
        for j in range(i + 1, len(boxes)):
            if boxes[j][0] is owner:
                continue                  # matplotlib spaces the text of one axes itself
            a, b = shrunk[i], shrunk[j]
            assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1], \
                f"{what} overlaps {boxes[j][1]}"
        for ax in fig.axes:
            if ax is owner or ax.get_label() == "<colorbar>" and what == "legend":
                continue
            area, a = ax.get_window_extent(renderer), shrunk[i]
            assert (a[2] <= area.x0 or area.x1 <= a[0] or a[3] <= area.y0 or area.y1 <= a[1]), \
                f"{what} runs into the plotting area of {ax.get_label() or ax.get_title() or 'another axes'}"


def _flight(rng, coast_s=5.0, name="flight.csv", modes=False) -> FlightLog:
    """Ground, boost at 2 g, coast (noise only), braking at 3 g; 250 Hz accelerometer."""
    fs = 250.0
    t = np.arange(0, 8 + coast_s, 1 / fs)
    lev = np.select([t < 1, t < 3, t < 3 + coast_s, t < 5 + coast_s], [1.0, 2.0, 0.0, 3.0], 1.0)
    ch = {a: 0.0039 * np.sqrt(fs / 2) * rng.standard_normal(t.size) for a in ACC}
    ch["acc_z_mps2"] = ch["acc_z_mps2"] - G0 * lev
    mode = None
    if modes:
        mode = np.select([t < 1, t < 3, t < 3 + coast_s, t < 5 + coast_s],
                         ["manual", "ascent", "microgravity", "braking"], "hold").astype(object)
        ch["pos_d_m"] = -np.cumsum(np.cumsum(G0 * (lev - 1.0)) / fs) / fs
        ch["vel_d_mps"] = np.gradient(ch["pos_d_m"], t)
        for i, c in enumerate(SERVO_CMD):
            ch[c] = 1500.0 + 100.0 * lev + i
    return FlightLog(t, ch, mode, source=name)


@pytest.fixture(scope="module")
def assessments():
    from zgtool.report.assess import assess_log

    rng = np.random.default_rng(7)
    return [assess_log(_flight(rng, c, f"f{c}.csv"), threshold_g=1e-2) for c in (4.8, 5.2)]


def test_the_fit_check_finds_a_clipped_label_and_an_overlap():
    from zgtool.figures import Margins, figure_grid

    fig, ax = figure_grid(4, 3, Margins(left_in=0.05))          # no room for the y tick labels
    ax.plot([0, 1], [0, 1000])
    with pytest.raises(AssertionError, match="leaves the canvas"):
        assert_fits(fig)
    fig, (top, bottom) = figure_grid(4, 4, Margins(row_gap_in=0.02), 2)   # the title lands on the x axis above
    top.set_xlabel("time (s)")
    bottom.set_title("a title")
    with pytest.raises(AssertionError, match="overlaps|runs into"):
        assert_fits(fig)
    fig, ax = figure_grid(4, 3, Margins())
    ax.plot([0, 1], [0, 1], label="a legend with no margin to stand in")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    with pytest.raises(AssertionError, match="leaves the canvas"):
        assert_fits(fig)


def test_log_tick_labels_are_plain_text():
    from zgtool.figures import figure_grid, log_ticks, plain_text, Margins

    # the four shapes of matplotlib's LogFormatterSciNotation labels, and the empty one
    assert plain_text(r"$\mathdefault{10^{-3}}$") == "10⁻³"
    assert plain_text(r"$\mathdefault{2\times10^{-5}}$") == "2×10⁻⁵"
    assert plain_text(r"$\mathdefault{-10^{12}}$") == "−10¹²"
    assert plain_text(r"$\mathdefault{0.5}$") == "0.5"
    assert plain_text("") == ""
    fig, ax = figure_grid(4, 3, Margins())
    ax.plot([1e-5, 1e2], [1e-4, 3e-4])
    ax.set_xscale("log")
    ax.set_yscale("log")
    log_ticks(ax, "both")
    fig.canvas.draw()                  # the labels are set at draw time
    labels = [t.get_text() for minor in (False, True) for t in (*ax.get_xticklabels(minor=minor),
                                                                 *ax.get_yticklabels(minor=minor)) if t.get_text()]
    assert "10⁻⁴" in labels and "10⁰" in labels          # decades of x (every other one labelled)
    assert "2×10⁻⁴" in labels                            # y spans less than a decade: minor ticks labelled
    assert not any("$" in t for t in labels)
    assert list(ax.xaxis.get_minor_locator().tick_values(1.0, 10.0)[:4]) == pytest.approx([0.2, 0.5, 2.0, 5.0])


def test_simulate_figures_have_fixed_margins_and_no_mathtext(assessments):
    from zgtool.report import plots
    from zgtool.sim.plot import mission_figure

    figures = [fig for _, fig in plots.flight_figures(assessments[0])]
    figures.append(mission_figure(_flight(np.random.default_rng(1), modes=True), 1e-3))
    for fig in figures:
        assert fig.get_layout_engine() is None            # nothing re-laid out when saved
        fig.canvas.draw()
        for ax in fig.axes:
            texts = [t.get_text() for minor in (False, True)
                     for t in (*ax.get_xticklabels(minor=minor), *ax.get_yticklabels(minor=minor))]
            assert not any("$" in t for t in texts), texts


def test_report_figures(assessments):
    from zgtool.report import plots

    captions = [c for c, fig in plots.flight_figures(assessments[0]) if assert_labelled(fig) is None]
    assert len(captions) == 5
    labels = ["a", "b"]
    for fig in (plots.curve_figure(assessments, labels), plots.aligned_levels_figure(assessments, labels)):
        assert_labelled(fig)


def test_report_peaks_named_by_what_they_are():
    from zgtool.report.transients import peak_label

    assert peak_label("boost", "logged phases") == "boost peak"
    assert peak_label("braking", "before and after the longest window") == "peak after the longest window"
    assert "boost" not in peak_label("boost", "before and after the longest window")


@pytest.mark.parametrize("fixed_pitch", [False, True])
def test_mission_figure_names_the_rotor_command(fixed_pitch):
    from zgtool.sim.plot import mission_figure

    fig = mission_figure(_flight(np.random.default_rng(1), modes=True), 1e-3, fixed_pitch=fixed_pitch)
    assert_labelled(fig)
    assert fig.axes[3].get_ylabel() == ("rotor speed command (rad/s)" if fixed_pitch else "servo command (us)")


def test_monte_carlo_figure_shows_both_thresholds_outcomes_and_faults():
    from zgtool.sim.montecarlo import summarize
    from zgtool.sim.plot import monte_carlo_figure

    rng = np.random.default_rng(3)
    n = 12
    df = pd.DataFrame({
        "longest_window_s": rng.uniform(0, 0.4, n), "longest_window_true_s": rng.uniform(0, 0.3, n),
        "longest_window_true_1e-2g_s": rng.uniform(2, 7.5, n), "inside_geofence": [True] * n,
        "max_radius_m": rng.uniform(1, 20, n), "max_altitude_m": rng.uniform(117, 121, n),
        "exit_status": ["completed"] * 6 + ["terminated"] * 4 + ["aborted"] * 2,
        "fault": [f"{i % 4 + 1}:{k}@{10 + i}" for i, k in enumerate(["stuck", "slow", "loss"] * 4)],
        "detected_s": [10.1 + i if i % 3 != 1 else np.nan for i in range(n)], "false_alarms": [0] * (n - 1) + [1]})
    summary = summarize(df, 4.0)
    fig = monte_carlo_figure(df, summary, 1e-3, 4.0)
    assert_labelled(fig)
    xlabels = [ax.get_xlabel() for ax in fig.axes]
    assert "longest window under 0.001 g (s)" in xlabels and "longest window under 0.01 g (s)" in xlabels
    status, faults = fig.axes[2], fig.axes[3]
    assert sorted(t.get_text() for t in status.get_xticklabels()) == ["aborted", "completed", "terminated"]
    assert [t.get_text() for t in faults.get_xticklabels()] == ["loss", "slow", "stuck", "false alarms"]
    # bar heights: per kind detected + not detected = injected (4 each); 1 false alarm
    totals = {}
    for bar_set in faults.containers:
        for rect, label in zip(bar_set, ["loss", "slow", "stuck", "false alarms"]):
            totals[label] = totals.get(label, 0) + rect.get_height()
    assert totals == {"loss": 4, "slow": 4, "stuck": 4, "false alarms": 1}
    assert json.dumps(summary)          # the summary the figure shows is the JSON one


def test_replay_and_diagnose_figures_have_units():
    from zgtool.diagnosis.plots import diagnose_figure, replay_figure

    t = np.linspace(0, 10, 500)
    wave = np.sin(t)
    series = {"t_s": t, "use": t > 1, **{n: (wave, 0.9 * wave) for n in ("acc_z", "kin_z", "acc_x", "alpha_x")}}
    fig = replay_figure(SimpleNamespace(series=series), "replay")
    assert_labelled(fig)
    assert "(rad/s²)" in fig.axes[-1].get_ylabel() and "(m/s²)" in fig.axes[0].get_ylabel()
    before = {n: wave for n in ("acc_x", "kin_x", "acc_z", "kin_z")}
    fig = diagnose_figure(before, {n: 0.1 * w for n, w in before.items()}, t, "with body_drag + accel_bias")
    assert_labelled(fig)
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["model as given", "with body_drag + accel_bias"]


def test_servo_figure_zooms_on_a_step_and_labels_time():
    from zgtool.models.servo import simulate_servo
    from zgtool.sysid.servo import ServoData, identify_servo
    from zgtool.sysid.servo_plot import servo_figure

    rng = np.random.default_rng(5)
    t = np.arange(0, 10, 0.005)
    u = np.round(1500 + 15 * np.sin(2 * np.pi * 0.7 * t) + np.where(t > 6.5, 40.0, 0.0))   # one 40 us step
    y = simulate_servo(t, u, 0.07, 2.0, 1.0, 0.0, 0.0, center_us=1500.0) + 0.3 * rng.standard_normal(t.size)
    fig = servo_figure(identify_servo(ServoData(t, u, y)))
    assert_labelled(fig)
    zoom = fig.axes[4]
    lo, hi = zoom.get_xlim()
    assert lo < 6.5 < hi and zoom.get_xlabel() == "time (s)" and fig.axes[3].get_xlabel() == "time (s)"


def test_sizing_figures(reference_vehicle):
    from zgtool.sizing import size
    from zgtool.sizing.plot import sweep_figure, swept_label, trajectory_figure

    report = size(reference_vehicle, sweep="airframe.mass_kg=6:12:3")
    assert_labelled(trajectory_figure(report.result))
    fig = sweep_figure(report.sweep, vacuum_limit_s=report.result.to_dict()["vacuum_limit_s"])
    assert_labelled(fig)
    assert fig.axes[0].get_xlabel() == "airframe.mass_kg (kg)"
    assert swept_label("rotor.max_shaft_power_w") == "rotor.max_shaft_power_w (W)"
    assert swept_label("airframe.drag_coefficient") == "airframe.drag_coefficient (as in the vehicle file)"


def test_bode_and_step_figures_of_a_known_loop():
    import control

    from zgtool.tuning.plots import bode_figure, step_figure

    loop = control.tf([40.0], [1.0, 6.0, 0.0]) * control.tf([1.0], [0.01, 1.0])     # type-1 loop with a lag
    gm, pm, _, _, wgc, _ = control.stability_margins(loop)
    rep = SimpleNamespace(crossover_hz=wgc / (2 * np.pi), gain_margin_db=20 * np.log10(gm), phase_margin_deg=pm,
                          disk_margin=0.8, rise_time_s=0.2, overshoot_pct=10.0, settling_time_s=1.0)
    assert_labelled(bode_figure("roll.rate", loop, rep))
    closed = control.feedback(loop, 1)
    result = SimpleNamespace(loops={"roll.rate": rep, "roll.angle": rep},
                             linear={"roll.rate": (loop, closed), "roll.angle": (loop, closed)})
    assert_labelled(step_figure(result, (np.linspace(0, 2, 50), np.ones(50))))


@pytest.mark.slow
def test_thrust_and_tune_figures_of_the_reference_vehicle(reference_vehicle):
    from zgtool.sysid.thrust import identify_thrust
    from zgtool.sysid.thrust_plot import thrust_figure
    from zgtool.tuning.plots import tune_figures
    from zgtool.tuning.tune import tune

    assert_labelled(thrust_figure(identify_thrust(PACKAGE / "vehicle" / "reference" / "thrust_stand.csv", folds=2)))
    figures = tune_figures(tune(reference_vehicle))
    assert "step_roll.png" in figures and "bode_roll_rate.png" in figures
    for fig in figures.values():
        assert_labelled(fig)


def test_cli_refuses_an_unknown_figure_suffix_before_any_work(tmp_path):
    from typer.testing import CliRunner

    from zgtool.cli.main import app

    res = CliRunner().invoke(app, ["size", "--out", str(tmp_path), "--plot", str(tmp_path / "t.jpgx")])
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"zgtool: error: {tmp_path / 't.jpgx'}: unknown figure format")
    assert "png" in lines[0] and "svg" in lines[0]
    assert list(tmp_path.iterdir()) == []                # nothing written, not even size.json
    res = CliRunner().invoke(app, ["size", "--out", str(tmp_path), "--plot", str(tmp_path / "t.svg"),
                                   "--step-s", "0.02"])
    assert res.exit_code == 0 and (tmp_path / "t.svg").read_text().lstrip().startswith("<?xml")
