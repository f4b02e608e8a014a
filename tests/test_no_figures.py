"""``--no-figures`` (simulate, simulate --monte-carlo, report --html) and the library keywords
behind it: no PNG and no HTML figure is rendered, and every other output is byte for byte the
one the same run writes with its figures."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from zgtool.cli.main import app

RENDERED = {".png", ".html"}
SHORT = ["--max-time-s", "3", "--seed", "2"]      # a 3-s flight: the outputs, not the mission


def _invoke(*args):
    res = CliRunner().invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res


def _files(folder) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.mark.parametrize("mc", [[], ["--monte-carlo", "2"]], ids=["single", "monte-carlo"])
def test_simulate_no_figures_writes_the_same_data_and_no_figure(tmp_path, mc):
    _invoke("simulate", *SHORT, *mc, "--out", tmp_path / "with", "--json", tmp_path / "with.json")
    res = _invoke("simulate", *SHORT, *mc, "--no-figures", "--out", tmp_path / "without",
                  "--json", tmp_path / "without.json")
    full, bare = _files(tmp_path / "with"), _files(tmp_path / "without")
    assert {n for n in full if n[n.rfind("."):] in RENDERED}             # the control does render them
    assert not {n for n in bare if n[n.rfind("."):] in RENDERED}
    assert bare == {n: b for n, b in full.items() if n[n.rfind("."):] not in RENDERED}
    assert (tmp_path / "with.json").read_bytes() == (tmp_path / "without.json").read_bytes()
    assert ".png" not in res.output.split("wrote")[-1]          # the closing line lists what was written


def test_report_html_without_figures_keeps_the_tables_and_the_json(tmp_path):
    from zgtool.io import write_log
    from zgtool.sim.run import fly
    from zgtool.sim.simulator import SimConfig
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.vehicle import load_vehicle

    vehicle = load_vehicle()
    log = fly(vehicle, resolve_gains(vehicle), SimConfig(max_time_s=12.0), seed=2).log
    write_log(log, tmp_path / "f.csv")
    _invoke("report", tmp_path / "f.csv", "--html", tmp_path / "with.html", "--json", tmp_path / "with.json")
    _invoke("report", tmp_path / "f.csv", "--html", tmp_path / "bare.html", "--json", tmp_path / "bare.json",
            "--no-figures")
    full, bare = (tmp_path / "with.html").read_text(), (tmp_path / "bare.html").read_text()
    assert full.count("<img") >= 3 and "<img" not in bare
    assert "Figures not rendered" in bare and "Figures of merit" in bare and "One-third-octave bands" in bare
    assert json.loads((tmp_path / "with.json").read_text()) == json.loads((tmp_path / "bare.json").read_text())


def test_write_run_rasterises_each_figure_once_and_none_without_figures(tmp_path, monkeypatch):
    # Every figure of the run folder is drawn to pixels and encoded once: mission.png and each
    # figure the report page embeds (matplotlib's layout pass draws nothing); figures=False none.
    import matplotlib.image

    from zgtool.report import plots
    from zgtool.report.assess import assess_log
    from zgtool.sim.run import fly, write_run
    from zgtool.sim.simulator import SimConfig
    from zgtool.tuning.defaults import resolve_gains
    from zgtool.vehicle import load_vehicle

    vehicle = load_vehicle()
    result = fly(vehicle, resolve_gains(vehicle), SimConfig(max_time_s=3.0), seed=2)
    drawn = []
    original = matplotlib.image.imsave

    def counted(fname, arr, **kwargs):
        drawn.append(arr.shape)
        return original(fname, arr, **kwargs)

    monkeypatch.setattr(matplotlib.image, "imsave", counted)
    (tmp_path / "bare").mkdir()
    write_run(result, vehicle, tmp_path / "bare", figures=False)
    assert drawn == []
    (tmp_path / "full").mkdir()
    write_run(result, vehicle, tmp_path / "full")
    expected = 1 + len(list(plots.flight_figures(assess_log(result.log, vehicle))))
    assert len(drawn) == expected
