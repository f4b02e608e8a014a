"""Self-contained HTML microgravity report: figures embedded as base64 PNG, inline CSS, no
script and no external resource, so it opens offline; a viewport meta and fluid layout make it
readable on a phone."""

from __future__ import annotations

import base64
import html
from pathlib import Path

from zgtool.version import __version__
from zgtool.report.assess import FlightAssessment
from zgtool.report.microgravity import claim_level
from zgtool.report.transients import peak_label
from zgtool.io.atomic import write_text
from zgtool.report.compare import LABELS
from zgtool.report.result import ReportResult

_CSS = """
*{box-sizing:border-box}
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:0 auto;padding:0.8rem;
max-width:60rem;line-height:1.45;color:#1b1b1b;background:#fff}
h1,h2{overflow-wrap:anywhere}h1{font-size:1.35rem;margin:0.3rem 0 0.6rem}h2{font-size:1.1rem;margin:1.4rem 0 0.4rem;
border-bottom:1px solid #ddd}h3{font-size:1rem;margin:1rem 0 0.3rem}
.verdict{padding:0.45rem 0.7rem;border-radius:0.3rem;margin:0.25rem 0;font-weight:600}
.pass{background:#e3f4e3;color:#145214}.fail{background:#fbe4e4;color:#7a1111}
.unverified{background:#fff3d6;color:#6b4a00}
.scroll{overflow-x:auto;-webkit-overflow-scrolling:touch;max-width:100%}
table{border-collapse:collapse;font-size:0.9rem;margin:0.3rem 0}
td,th{border:1px solid #ccc;padding:0.25rem 0.5rem;text-align:left;vertical-align:top}
td.n{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
figure{margin:0.8rem 0}img{max-width:100%;height:auto;display:block;border:1px solid #eee}
figcaption{font-size:0.85rem;color:#555}.note{font-size:0.85rem;color:#555}
@media (max-width:30rem){body{padding:0.5rem}table{font-size:0.8rem}td,th{padding:0.2rem 0.3rem}}
"""


def _e(x) -> str:
    return html.escape(str(x))


def _num(v, fmt="{:.4g}", unit="") -> str:
    if v is None:
        return "–"
    return fmt.format(v) + (f" {unit}" if unit else "")


def _level(v, floor) -> str:
    """A level in g, or the words that refuse to claim it under the noise floor."""
    if v is None:
        return "–"
    return f"below noise floor {floor:.2g} g" if v < floor else f"{v:.3g} g"


def _table(rows, header=None) -> str:
    out = ['<div class="scroll"><table>']
    if header:
        out.append("<tr>" + "".join(f"<th>{_e(h)}</th>" for h in header) + "</tr>")
    for row in rows:
        cells = [f"<th>{_e(row[0])}</th>"] + [f'<td class="n">{_e(c)}</td>' for c in row[1:]]
        out.append("<tr>" + "".join(cells) + "</tr>")
    out.append("</table></div>")
    return "".join(out)


def _figure(caption: str, fig) -> str:
    from zgtool.figures import figure_png

    data = base64.b64encode(figure_png(fig)).decode("ascii")
    return (f'<figure><img alt="{_e(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{_e(caption)}</figcaption></figure>")


def _verdicts(a: FlightAssessment) -> str:
    out = []
    for r in a.score.requirements:
        cls = "unverified" if r["passed"] is None else ("pass" if r["passed"] else "fail")
        out.append(f'<div class="verdict {cls}">{_e(r["verdict"])}</div>')
    return "".join(out)


def _numbers(a: FlightAssessment) -> str:
    s, fl = a.score, a.score.noise_floor_g
    lw = s.longest_window
    rows = [
        ("longest window", _num(s.longest_window_s, "{:.3f}", "s")
         + ("" if lw is None else f" ({lw[0]:.3f} to {lw[1]:.3f} s)")),
        ("threshold", f"{s.threshold_g:.3g} g"),
        (f"best level held {s.required_s:g} s", claim_level(s.best_level_g_for_required_s, fl)),
        ("total time under threshold", _num(s.total_under_threshold_s, "{:.3f}", "s")),
        ("windows", str(len(s.windows))),
        ("noise floor (from the log)", f"{fl:.2g} g ({s.noise_floor_source})"),
        ("noise floor (vehicle IMU spec)", _num(a.noise_floor_vehicle_g, "{:.2g}", "g")),
        ("low-pass", f"{s.lowpass_hz:g} Hz, Butterworth order 4, zero-phase" if s.lowpass_hz else "none"),
        ("sample rate", f"{s.sample_rate_hz:.5g} Hz" + (" (resampled)" if s.resampled else "")),
        ("log duration", f"{s.duration_s:.3f} s"),
    ]
    for ax, d in s.per_axis.items():
        rows.append((f"axis {ax}: longest window", f"{d['longest_window_s']:.3f} s; best level "
                     + claim_level(d["best_level_g_for_required_s"], fl)))
    hg = s.hypergravity
    for phase in ("boost", "braking"):
        p = hg.get(phase)
        rows.append((peak_label(phase, hg.get("basis")), "–" if p is None else f"{p['peak_g']:.3g} g at {p['t_s']:.3f} s"))
    for name, tr in (("entry", s.entry), ("exit", s.exit)):
        if tr is not None:
            rows.append((f"{name} transient", f"settling {_num(tr['settling_time_s'], '{:.3f}', 's')}, "
                         f"peak jerk {_num(tr['peak_jerk_mps3'], '{:.3g}', 'm/s³')}"))
    return _table(rows)


def _inside(a: FlightAssessment) -> str:
    s = a.score
    if s.inside is None:
        return '<p class="note">No window under the threshold.</p>'
    fl, st = s.noise_floor_g, s.inside
    vib = st["vibratory_rms_g"]
    rows = []
    for ax in ("x", "y", "z"):
        d = st[ax]
        rows.append((ax, f"{d['mean_g']:+.3g} g", _level(d["rms_g"], fl), _level(d["peak_g"], fl),
                     "–" if vib is None else f"{vib[ax]:.3g} g"))
    lv = st["level"]
    rows.append(("level", _level(lv["mean_g"], fl), _level(lv["rms_g"], fl), _level(lv["peak_g"], fl),
                 "–" if vib is None else f"{vib['rss']:.3g} g (RSS)"))
    return _table(rows, header=("", "mean", "RMS", "peak", "vibratory RMS above low-pass"))


def _bands(a: FlightAssessment) -> str:
    b = a.bands
    if b is None:
        return '<p class="note">No window long enough for one-third-octave bands.</p>'
    noise = b.noise_rss_g if b.noise_rss_g is not None else [None] * len(b.centre_hz)
    rows = [(f"{c:.3g} Hz", f"{r:.3g} g", _num(nz, "{:.3g}", "g"), "–" if lim != lim else f"{lim:.3g} g",
             "–" if lim != lim else ("above" if r > lim else "under"))
            for c, r, nz, lim in zip(b.centre_hz, b.rss_g, noise, b.iss_limit_g)]
    return (_table(rows, header=("band centre", "RSS band RMS", "sensor noise share", "ISS requirement", "")) +
            '<p class="note">ISS vibratory requirement (SSP 41000): 1.6 µg to 0.1 Hz, f×16 µg to 100 Hz, '
            "1600 µg to 300 Hz, band RMS over 100-s averages on orbit. Shown for information; "
            f"resolution {b.resolution_hz:.3g} Hz.</p>")


def _flight_section(a: FlightAssessment, title: str, figures: bool) -> str:
    parts = [f"<h2>{_e(title)}</h2>", _verdicts(a), "<h3>Figures of merit</h3>", _numbers(a),
             "<h3>Inside the longest window</h3>", _inside(a), "<h3>One-third-octave bands</h3>", _bands(a)]
    if figures:
        from zgtool.report import plots       # matplotlib loads only for a page with figures

        parts += [_figure(cap, fig) for cap, fig in plots.flight_figures(a)]
    return "".join(parts)


def _comparison_section(result: ReportResult, figures: bool) -> str:
    cmp = result.comparison
    labels = [Path(f.source).name for f in result.flights]
    vals, rep = cmp.values(), cmp.repeatability()
    header = ["figure of merit", *labels, "median", "range", "IQR"]
    rows = [(LABELS[name], *[_num(v) for v in vals[name]], _num(rep[name]["median"]), _num(rep[name]["range"]),
             _num(rep[name]["iqr"])) for name in vals]
    table = "<h2>Flights side by side</h2>" + _table(rows, header=header)
    if not figures:
        return table
    from zgtool.report import plots

    return (table + _figure("Longest window against threshold, all flights", plots.curve_figure(result.flights, labels))
            + _figure("Levels aligned at each longest-window start", plots.aligned_levels_figure(result.flights, labels)))


def render_html(result: ReportResult, outcome: str | None = None, figures: bool = True) -> str:
    """The page; ``outcome`` (a simulated flight's outcome in words) is stated under the title;
    ``figures=False``: the tables and verdicts without the rendered figures (said on the page)."""
    flights = result.flights
    title = ("Microgravity report: " + Path(flights[0].source).name if len(flights) == 1
             else f"Microgravity comparison of {len(flights)} flights")
    body = [f"<h1>{_e(title)}</h1>",
            f'<p class="note">zgtool {__version__}; level = |specific force| / g0; a level under the '
            "sensor noise floor is not claimed.</p>"]
    if not figures:
        body.append('<p class="note">Figures not rendered for this page.</p>')
    if outcome:
        body.append(f"<h2>Outcome</h2><p>{_e(outcome)}</p>")
    if len(flights) > 1:
        body.append(_comparison_section(result, figures))
    for a in flights:
        body.append(_flight_section(a, Path(a.source).name if len(flights) > 1 else "Flight: " + a.source, figures))
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{_e(title)}</title><style>{_CSS}</style></head><body>"
            + "".join(body) + "</body></html>\n")


def write_html(result: ReportResult, path: str | Path, outcome: str | None = None, figures: bool = True) -> None:
    """Render and write the report atomically (``figures``: as in ``render_html``)."""
    write_text(path, render_html(result, outcome, figures))
