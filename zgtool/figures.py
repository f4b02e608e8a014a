"""Figures without pyplot: every plot function of zgtool builds a ``matplotlib.figure.Figure``
directly, so importing zgtool never selects a backend (a notebook keeps its inline figures) and
no global figure registry holds them. The callers that write files save the figure here.

The layout is matplotlib's constrained layout, solved once when the figure is drawn, instead of
``tight_layout`` or ``bbox_inches="tight"`` (which draws the figure a second time to measure it).
"""

from __future__ import annotations

import io
from pathlib import Path

from matplotlib.backend_bases import FigureCanvasBase
from matplotlib.figure import Figure

from zgtool.errors import ZgtoolError
from zgtool.io.atomic import write_with

#: resolution of every raster figure zgtool writes (dots per inch)
DPI = 110


def new_figure(width_in: float, height_in: float) -> Figure:
    """A blank figure of ``width_in`` x ``height_in`` inches with constrained layout."""
    return Figure(figsize=(width_in, height_in), layout="constrained")


def legend_outside(ax, **options):
    """The legend of ``ax`` to the right of it, clear of the data (constrained layout makes room)."""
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
    write_with(path, lambda tmp: fig.savefig(tmp, format=fmt, dpi=dpi))
    return Path(path)


def figure_png(fig: Figure, dpi: int = DPI) -> bytes:
    """``fig`` as PNG bytes (for the self-contained HTML pages)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()
