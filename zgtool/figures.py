"""Figures without pyplot: every plot function of zgtool builds a ``matplotlib.figure.Figure``
directly, so importing zgtool never selects a backend (a notebook keeps its inline figures) and
no global figure registry holds them. The callers that write files save the figure here.

Layout, two ways, neither of them ``tight_layout`` or ``bbox_inches="tight"`` (which draw the
figure a second time to measure it):

- fixed margins (``figure_grid``): the space for tick labels, axis labels, titles and outside
  legends chosen once per figure type, in inches, so saving measures no text to place the axes.
  The figures `zgtool simulate` and `zgtool report --html` write use it: matplotlib's constrained
  layout took 0.6 of their 1.7 s (6 figures, 2 cores), measured with cProfile. The tests draw
  every such figure and check that no label leaves the canvas or runs into another axes';
- constrained layout (``new_figure``), solved when the figure is drawn, where the text is not
  known in advance (file names in legends) and for the figures of the slower commands.

Log axes (``log_ticks``) get plain-text tick labels (10⁻³ in Unicode superscripts, not the
mathtext ``$10^{-3}$``: the same labels without a mathtext parse each) and minor ticks at 2 and
5 of each decade, not at 2 to 9: a 1-2-5 grid, and a quarter of the tick objects matplotlib
builds and draws (216 of the 400 ticks of a simulated flight's figures were minor log ticks).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.figure import Figure
from matplotlib.ticker import LogFormatterSciNotation, LogLocator

from zgtool.errors import ZgtoolError
from zgtool.io.atomic import write_with

#: Resolution of every raster figure zgtool writes (dots per inch): 100 makes an 8-inch report
#: figure 800 pixels wide, its 10-point text 14 pixels high (it was 110; each figure now draws and
#: encodes 17 % fewer pixels).
DPI = 100
#: zlib level of the PNGs (PIL's default is 6): level 1 encodes the six figures of a simulated
#: flight in a third of the time, for files about 15 % larger (measured: 390 kB against 360 kB).
PNG_COMPRESS_LEVEL = 1
#: Room (in) an outside legend of ``legend_outside`` needs right of its axes: the widest label
#: the figures use ("|specific force|," at 8 pt), the handle, the padding and the 1 % gap.
LEGEND_RIGHT_IN = 1.55


def new_figure(width_in: float, height_in: float) -> Figure:
    """A blank figure of ``width_in`` x ``height_in`` inches with constrained layout."""
    return Figure(figsize=(width_in, height_in), layout="constrained")


@dataclass(frozen=True)
class Margins:
    """The space (inches) a grid of axes leaves at each edge of its figure and between its rows
    and columns, for what is drawn outside the axes: tick labels and axis labels (left, bottom),
    titles (top, between rows), outside legends and colour bars (right)."""

    left_in: float = 0.85
    right_in: float = 0.25
    bottom_in: float = 0.55
    top_in: float = 0.35
    row_gap_in: float = 0.75
    col_gap_in: float = 0.9


def figure_grid(width_in: float, height_in: float, margins: Margins, nrows: int = 1, ncols: int = 1,
                **subplots_options):
    """(Figure, axes): ``nrows`` x ``ncols`` axes placed by ``margins``, no layout engine."""
    fig = Figure(figsize=(width_in, height_in))
    axes_w = (width_in - margins.left_in - margins.right_in - (ncols - 1) * margins.col_gap_in) / ncols
    axes_h = (height_in - margins.bottom_in - margins.top_in - (nrows - 1) * margins.row_gap_in) / nrows
    # subplots_adjust takes the edges as fractions of the figure, the gaps as fractions of the
    # mean axes width (wspace) and height (hspace).
    fig.subplots_adjust(left=margins.left_in / width_in, right=1.0 - margins.right_in / width_in,
                        bottom=margins.bottom_in / height_in, top=1.0 - margins.top_in / height_in,
                        wspace=margins.col_gap_in / axes_w, hspace=margins.row_gap_in / axes_h)
    return fig, fig.subplots(nrows, ncols, **subplots_options)


def set_title(ax, text: str, **options):
    """``ax.set_title`` at the height matplotlib gives it anyway (just above an axes with no tick
    labels on top); stated, the title is not re-placed, with a measurement of every tick label
    of the row, each time the figure is drawn."""
    return ax.set_title(text, y=1.0, **options)


_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")


class PlainLogFormatter(LogFormatterSciNotation):
    """matplotlib's log-axis labels (which ticks get one, and the number) as plain text: 10⁻³,
    2×10⁻³, 0.5 instead of the mathtext ``$\\mathdefault{10^{-3}}$``, whose layout costs a
    mathtext parse per distinct label (0.4 s of the report's figures, measured)."""

    def __call__(self, x, pos=None) -> str:
        return plain_text(super().__call__(x, pos))


def plain_text(label: str) -> str:
    """A label of ``LogFormatterSciNotation`` (``$\\mathdefault{-2\\times10^{-3}}$``, ``''``) as plain
    text with Unicode superscripts and minus signs (−2×10⁻³)."""
    if not (label.startswith("$\\mathdefault{") and label.endswith("}$")):
        return label
    body = label[len("$\\mathdefault{"):-2].replace("\\times", "×")
    mantissa, _, exponent = body.partition("^{")
    return mantissa.replace("-", "−") + exponent.rstrip("}").translate(_SUPERSCRIPT)


#: Where a log axis has minor ticks, in each decade.
LOG_MINOR_SUBS = (2.0, 5.0)


def log_ticks(ax, which: str = "y") -> None:
    """The ticks of the log ``which`` axis ("x", "y" or "both") of ``ax``: minor ones at
    ``LOG_MINOR_SUBS``, labels in plain text (``PlainLogFormatter``) on the ticks matplotlib's
    log scale labels. Call after ``set_xscale``/``set_yscale("log")``, which install the defaults."""
    for axis in ((ax.xaxis, ax.yaxis) if which == "both" else (getattr(ax, f"{which}axis"),)):
        base, minor = axis.get_transform().base, axis.get_minor_formatter()
        axis.set_minor_locator(LogLocator(base, subs=LOG_MINOR_SUBS))
        axis.set_major_formatter(PlainLogFormatter(base))
        axis.set_minor_formatter(PlainLogFormatter(base, labelOnlyBase=minor.labelOnlyBase,
                                                   minor_thresholds=minor.minor_thresholds))


def legend_outside(ax, **options):
    """The legend of ``ax`` to the right of it, clear of the data (constrained layout makes room;
    with ``figure_grid``, a right margin of ``LEGEND_RIGHT_IN``)."""
    return ax.legend(**{"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "fontsize": 8, "borderaxespad": 0.0,
                        **options})


def figure_format(path: str | Path) -> str:
    """The format matplotlib writes for ``path``'s suffix (png, svg, pdf, ...); an unknown or
    missing suffix is refused with one line naming the file, before any work is done."""
    suffix = Path(path).suffix.lower().lstrip(".")
    known = FigureCanvasBase.get_supported_filetypes()
    if suffix not in known:
        raise ZgtoolError(f"{path}: unknown figure format '.{suffix}' (known: {', '.join(sorted(known))})")
    return suffix


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` in the format its suffix names, atomically (whole or nothing)."""
    fmt = figure_format(path)
    options = {"pil_kwargs": {"compress_level": PNG_COMPRESS_LEVEL}} if fmt == "png" else {}
    write_with(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi, **options))
    return Path(path)


def figure_png(fig: Figure, dpi: int = DPI) -> bytes:
    """``fig`` as PNG bytes (for the self-contained HTML pages)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, pil_kwargs={"compress_level": PNG_COMPRESS_LEVEL})
    return buf.getvalue()
