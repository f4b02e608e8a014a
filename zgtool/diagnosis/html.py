"""``zgtool diagnose --html FILE``: one self-contained page (figures embedded as PNG data URIs)."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from zgtool.diagnosis.plots import diagnose_figure
from zgtool.figures import figure_png
from zgtool.io.atomic import write_text

_CSS = """body{font-family:system-ui,sans-serif;max-width:60rem;margin:auto;padding:1rem;color:#222}
table{border-collapse:collapse;margin:0.5rem 0}td,th{border:1px solid #ccc;padding:0.25rem 0.5rem;text-align:left}
td.n{text-align:right;font-variant-numeric:tabular-nums}img{max-width:100%;height:auto}
.scroll{overflow-x:auto}.win{background:#e6f4e6}.note{font-size:0.85rem;color:#555}"""


def _e(x) -> str:
    return html.escape(str(x))


def _ranking(result) -> str:
    rows = ["<tr><th>effect</th><th>BIC drop</th><th>parameters [95 % interval]</th></tr>"]
    for r in result.ranking:
        params = "<br>".join(f"{_e(k)} = {v['value']:.4g} [{v['interval'][0]:.4g}, {v['interval'][1]:.4g}] {_e(v['unit'])}"
                             for k, v in r["parameters"].items())
        cls = ' class="win"' if r["effect"] == result.effect else ""
        rows.append(f"<tr{cls}><td>{_e(r['effect'])}</td><td class=\"n\">{r['delta_bic']:.1f}</td><td>{params}</td></tr>")
    return '<div class="scroll"><table>' + "".join(rows) + "</table></div>"


def _disagreement(result) -> str:
    chans = sorted({c for row in result.disagreement.values() for c in row})
    rows = ["<tr><th>phase</th>" + "".join(f"<th>{_e(c)}</th>" for c in chans) + "</tr>"]
    for phase, row in result.disagreement.items():
        rows.append(f"<tr><td>{_e(phase)}</td>" + "".join(
            f'<td class="n">{row[c]:.1f}</td>' if c in row else "<td>-</td>" for c in chans) + "</tr>")
    return '<div class="scroll"><table>' + "".join(rows) + "</table></div>"


def _traj(v) -> str:
    return "-" if v is None else f"{v:.3g}"


def _steps(result) -> str:
    rows = ["<tr><th>step</th><th>effect</th><th>BIC drop</th><th>parameters [95 % interval] (final joint fit)</th>"
            "<th>physical gap (noise-model units)</th><th>trajectory gap (m/s)</th></tr>",
            f"<tr><td class='n'>0</td><td>model as given</td><td></td><td></td><td class='n'>{result.gap_before:.3g}"
            f"</td><td class='n'>{_traj(result.gap_before_trajectory)}</td></tr>"]
    for i, e in enumerate(result.effects, 1):
        params = "<br>".join(f"{_e(k)} = {v['value']:.4g} [{v['interval'][0]:.4g}, {v['interval'][1]:.4g}] "
                             f"{_e(v['unit'])}" for k, v in e["parameters"].items())
        rows.append(f"<tr class='win'><td class='n'>{i}</td><td>{_e(e['effect'])}</td><td class='n'>{e['score']:.1f}"
                    f"</td><td>{params}</td><td class='n'>{e['gap_after']:.3g}</td>"
                    f"<td class='n'>{_traj(e['gap_after_trajectory'])}</td></tr>")
    stop = result.stopped
    note = _e(stop.get("reason", ""))
    if "effect" in stop:
        note += f" ({_e(stop['effect'])}, BIC drop {stop['delta_bic']:.1f}: {_e(stop.get('why', ''))})"
    return ('<div class="scroll"><table>' + "".join(rows) + "</table></div>"
            f"<p class='note'>Each row: the model with that effect and the rows above, refitted together. "
            f"Trajectory gap: RMS NED velocity error at the ends of open-loop windows re-initialised from the "
            f"log. Search stopped: {note}.</p>")


def render_html(result, vehicle, logs) -> str:
    s = result.series
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><meta name='viewport' "
             f"content='width=device-width,initial-scale=1'><title>zgtool diagnose</title><style>{_CSS}</style>"
             f"</head><body><h1>zgtool diagnose</h1>",
             f"<p>logs: {', '.join(_e(p) for p in logs)}; vehicle: {_e(vehicle.source)}</p>",
             f"<h2>Effect: {_e(', '.join(e['effect'] for e in result.effects) or result.effect)}</h2>",
             f"<p>physical gap (force and sensor residual RMS in noise-model units, 1 = noise only) on {'held-out ' if result.held_out else ''}"
             f"{_e(result.gap_log)}: {result.gap_before:.3g} &rarr; {result.gap_after:.3g}; "
             f"threshold BIC drop {result.threshold_delta_bic:g}</p>",
             "<h2>Effects found in turn</h2>", _steps(result),
             "<h2>Candidates (first round, against the model as given)</h2>", _ranking(result),
             "<h2>Where the model as given disagrees</h2>", _disagreement(result),
             "<p class='note'>acc_*: accelerometer minus model specific force (body axes); kin_*: specific force "
             "from the logged velocity minus model. A sensor error moves only acc_*, a real force both.</p>"]
    if s:
        found = " + ".join(e["effect"] for e in result.effects)
        fig = diagnose_figure(s["before"], s["after"], s["t_s"], f"with {found}" if found else "no effect found")
        data = base64.b64encode(figure_png(fig)).decode("ascii")
        parts.append(f"<h2>Residuals before and after</h2><img alt='residuals' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_html(result, vehicle, logs, path) -> None:
    write_text(Path(path), render_html(result, vehicle, logs))
