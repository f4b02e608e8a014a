"""Tables read at 80 columns: no cell truncated with an ellipsis and no line wider than the
terminal, for the commands whose tables were found wrapped or cut (issue 11 item 5)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args, cwd) -> str:
    env = {**os.environ, "COLUMNS": "80", "PYTHONPATH": str(ROOT)}
    res = subprocess.run([sys.executable, "-m", "zgtool", *args], cwd=cwd, env=env, capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-1500:]
    return res.stdout


def _problems(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if len(ln) > 80 or "…" in ln]


@pytest.mark.slow
def test_simulate_replay_diagnose_and_tune_tables_fit_80_columns(tmp_path):
    sim = _run(["simulate", "--out", "run"], tmp_path)
    replay = _run(["simulate", "--replay", "run/flight.csv", "--out", "replay"], tmp_path)
    diagnose = _run(["diagnose", "run/flight.csv"], tmp_path)
    tune = _run(["tune"], tmp_path)
    for name, text in (("simulate", sim), ("replay", replay), ("diagnose", diagnose), ("tune", tune)):
        assert _problems(text) == [], name
    # the replay table keeps one line per signal (it wrapped every cell over 2-3 lines)
    body = [ln for ln in replay.splitlines() if ln.startswith("│")]
    assert sum(ln.split("│")[1].strip() == "" for ln in body) == 0


@pytest.mark.parametrize("command", [[], ["size"], ["vehicle"], ["sysid", "thrust"], ["sysid", "servo"], ["tune"],
                                     ["simulate"], ["report"], ["diagnose"], ["log", "info"], ["log", "convert"]])
def test_help_has_no_markup_leaks(command):
    # no escaped rich markup, no unrounded defaults, no pointers to a file a user may not have
    import re

    from typer.testing import CliRunner

    from zgtool.cli.main import app

    res = CliRunner().invoke(app, [*command, "--help"], env={"COLUMNS": "80"})
    assert res.exit_code == 0, res.output
    assert "\\[" not in res.output
    assert not re.search(r"\d\.\d{8,}", res.output)
    assert "SPEC section" not in res.output
