"""Print-ready matplotlib settings shared by every figure the suite writes.

IEEE-style sizes: one column is 3.5 in wide, a full two-column page 7.16 in; text is 7-8 pt
at those sizes (so a figure is printed at 100 %, never scaled down). PDFs embed TrueType
(Type 42) fonts, not Type 3 (PDF checkers such as IEEE PDF eXpress reject Type 3).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

COLUMN_IN = 3.5  # one column of a two-column paper (in)
PAGE_IN = 7.16  # the full text width of a two-column paper (in)
PNG_DPI = 200

PRINT_RC: dict[str, Any] = {
    "pdf.fonttype": 42,
    "ps.fonttype": 42,
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "legend.fontsize": 7,
    "figure.titlesize": 9,
    "axes.linewidth": 0.6,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "lines.linewidth": 1.2,
    "lines.markersize": 4,
    "legend.frameon": False,
    "savefig.dpi": PNG_DPI,
    "figure.dpi": 100,
}


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the Agg backend with :data:`PRINT_RC` applied."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    matplotlib.rcParams.update(PRINT_RC)
    return plt


def save_figure(
    fig: Any, directory: Path, stem: str, exts: tuple[str, ...] = ("png", "pdf")
) -> list[Path]:
    """Write ``directory/stem.<ext>`` for each extension (each through a temporary file,
    so a reader never sees half a figure; PNG at :data:`PNG_DPI`), close the figure and
    return the paths."""
    out = []
    for ext in exts:
        path = directory / f"{stem}.{ext}"
        tmp = directory / f".{stem}.tmp.{ext}"
        fig.savefig(tmp, dpi=PNG_DPI if ext == "png" else None, bbox_inches="tight")
        tmp.replace(path)
        out.append(path)
    pyplot().close(fig)
    return out
