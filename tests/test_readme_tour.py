"""The README's tour runs as written in a plain folder with only the shipped `data/` (no
`../shared`), and prints the numbers the README quotes."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")

#: Figures the README quotes, as the command prints them: (command prefix, printed text).
QUOTED = [
    ("zgtool size", "6.445"),
    ("zgtool size", "4.75"),
    ("zgtool sysid thrust", "bem_momentum"),
    ("zgtool sysid thrust", "0.012 %"),
    ("zgtool sysid thrust", "1.14 % of range"),
    ("zgtool sysid servo", "0.07494"),
    ("zgtool sysid servo", "5.004"),
    ("zgtool tune", "2.12"),
    ("zgtool tune", "103"),
    ("zgtool simulate --out reports/mission", "6.924"),
    ("zgtool simulate --out reports/mission", "117.35"),
    ("zgtool simulate --fault 2:stuck@18.4", "27.4 m/s"),
    ("zgtool simulate --fault 2:stuck@18.4", "87.5"),
    ("zgtool report reports/mission", "0.000474"),
    ("zgtool report data/freefall", "0.614"),
    ("zgtool diagnose", "[1.597, 1.605]"),
    ("zgtool diagnose", "0.2496 [0.2412"),
]


def tour_commands() -> list[str]:
    """Every `zgtool ...` line of the tour, in order (the Monte Carlo of 200 takes minutes: the
    Monte Carlo tests cover it)."""
    tour = README.split("## Tour of the commands", 1)[1].split("\n## ", 1)[0]
    lines = [ln.strip() for ln in tour.splitlines() if ln.startswith("    zgtool ")]
    return [ln for ln in lines if "--monte-carlo" not in ln]


def test_every_quoted_figure_is_in_the_readme():
    missing = [text for _, text in QUOTED if text not in README]
    assert not missing, f"quoted in the test but not in the README: {missing}"


@pytest.mark.slow
def test_the_tour_runs_in_a_plain_folder(tmp_path, monkeypatch):
    """Each tour line is run as the `zgtool` command does (its Typer app, in this process, so
    the ~2 s start-up of a Python with numpy, scipy and numba is paid once, not 20 times), from
    a plain folder holding only the shipped data/."""
    from typer.testing import CliRunner

    from zgtool.cli.main import app

    work = tmp_path / "clone"
    work.mkdir()
    shutil.copytree(ROOT / "data", work / "data")
    monkeypatch.chdir(work)
    monkeypatch.setenv("COLUMNS", "100")
    outputs = {}
    for line in tour_commands():
        res = CliRunner().invoke(app, line.split()[1:])
        assert res.exit_code == 0, (line, res.output[-1500:], res.exception)
        outputs[line] = re.sub(r"\s+", " ", res.stdout)
    for prefix, text in QUOTED:
        printed = " ".join(out for cmd, out in outputs.items() if cmd.startswith(prefix))
        assert text in printed, (prefix, text)
    assert not (tmp_path / "shared").exists()
