"""How every SwarmTouch figure is sized and saved: formats, resolution, fonts and the paper style.

One place for what a reviewer checks in a figure (``swarmtouch plot`` and ``study analyze``
both use it):

- ``formats``: any of png, pdf, svg; PDF and SVG are vector (lines and text, no raster);
- ``dpi``: the PNG's resolution (300 by default, what IEEE asks for line art in raster form);
- fonts: PDF embeds TrueType fonts (``pdf.fonttype = 42``, not Type 3 bitmaps, which IEEE's
  PDF eXpress rejects); SVG turns glyphs into paths (``svg.fonttype = "path"``), so the file
  shows the same on a machine without the font;
- ``style``: ``screen`` (large, for looking at) or ``paper``: IEEE's one column (3.5 in) or
  two columns (7.16 in) wide, 8 pt text, so a figure is printed at 100 % and stays readable.

Figures carry no "Fig. N" titles (captions belong to the paper); their file names keep the
figure numbers.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Sequence

FORMATS = ("png", "pdf", "svg")
STYLES = ("screen", "paper")
DEFAULT_DPI = 300

IEEE_COLUMN_IN = 3.5
"""Width of one IEEE two-column-format column [in]."""
IEEE_TWO_COLUMNS_IN = 7.16
"""Width of a figure spanning both IEEE columns [in]."""

_SCREEN_WIDTH_IN = {1: 8.0, 2: 12.0}
_PAPER_FONT_PT = 8.0

# Fonts embedded whole as TrueType (42) in PDF, glyphs as paths in SVG: vector, self-contained.
_VECTOR_RC = {"pdf.fonttype": 42, "ps.fonttype": 42, "svg.fonttype": "path"}
_PAPER_RC = {
    "font.size": _PAPER_FONT_PT, "axes.titlesize": _PAPER_FONT_PT, "axes.labelsize": _PAPER_FONT_PT,
    "xtick.labelsize": _PAPER_FONT_PT - 1, "ytick.labelsize": _PAPER_FONT_PT - 1,
    "legend.fontsize": _PAPER_FONT_PT - 1, "figure.titlesize": _PAPER_FONT_PT + 1,
    "lines.linewidth": 1.0, "axes.linewidth": 0.6, "grid.linewidth": 0.4, "lines.markersize": 4,
    "xtick.major.width": 0.6, "ytick.major.width": 0.6, "legend.frameon": False,
    "savefig.pad_inches": 0.02,
}


class FigureOptionError(ValueError):
    """A format, resolution or style that cannot be used; the message says which are."""


@dataclass(frozen=True)
class FigureOptions:
    """How figures are written.

    Attributes
    ----------
    formats : tuple of str
        File formats, each one of :data:`FORMATS`; one file per figure and format.
    dpi : int
        Resolution of PNGs [dots per inch].
    style : str
        ``"screen"`` or ``"paper"`` (IEEE column widths, 8 pt text).
    """

    formats: tuple[str, ...] = ("png",)
    dpi: int = DEFAULT_DPI
    style: str = "screen"

    def __post_init__(self) -> None:
        unknown = [f for f in self.formats if f not in FORMATS]
        if not self.formats or unknown:
            raise FigureOptionError(f"format {', '.join(unknown) or '(none)'}: use one or more of {', '.join(FORMATS)}")
        if len(set(self.formats)) != len(self.formats):
            raise FigureOptionError(f"formats {', '.join(self.formats)}: name each format once")
        if isinstance(self.dpi, bool) or not isinstance(self.dpi, int) or not 50 <= self.dpi <= 2400:
            raise FigureOptionError(f"dpi {self.dpi!r}: use a whole number from 50 to 2400 (300 for print)")
        if self.style not in STYLES:
            raise FigureOptionError(f"style {self.style!r}: use {' or '.join(STYLES)}")

    @property
    def paper(self) -> bool:
        return self.style == "paper"

    def size_in(self, columns: int, aspect: float) -> tuple[float, float]:
        """``(width, height)`` of a figure ``columns`` (1 or 2) wide with height = ``aspect`` x width [in]."""
        if columns not in (1, 2):
            raise ValueError(f"columns {columns}: 1 or 2")
        width = (IEEE_COLUMN_IN if columns == 1 else IEEE_TWO_COLUMNS_IN) if self.paper else _SCREEN_WIDTH_IN[columns]
        return width, round(width * aspect, 3)

    def rc(self) -> dict:
        """matplotlib rcParams for this style."""
        return {**_VECTOR_RC, **(_PAPER_RC if self.paper else {})}

    @contextlib.contextmanager
    def context(self) -> Iterator[None]:
        """matplotlib's rcParams set for this style while figures are made and saved."""
        import matplotlib

        with matplotlib.rc_context(self.rc()):
            yield

    def save(self, figure, out_dir: Path, stem: str) -> list[Path]:
        """Write ``figure`` as ``out_dir/stem.<format>`` for every format; returns the paths.

        Call inside :meth:`context` (the fonts are chosen when the file is written).
        """
        out_dir.mkdir(parents=True, exist_ok=True)
        paths = []
        for fmt in self.formats:
            path = out_dir / f"{stem}.{fmt}"
            metadata = {"Creator": "SwarmTouch"} if fmt in ("pdf", "svg") else None
            # Paper figures keep their exact column width (the layout engine fills it); screen
            # figures are cropped to their content.
            figure.savefig(path, format=fmt, dpi=self.dpi, bbox_inches=None if self.paper else "tight",
                           metadata=metadata)
            paths.append(path)
        return paths


def parse_formats(values: Sequence[str] | None) -> tuple[str, ...]:
    """``--format`` values (repeated or comma-separated, e.g. ``png,pdf``) as a tuple; png by default."""
    if not values:
        return ("png",)
    out: list[str] = []
    for value in values:
        out += [v.strip().lower().lstrip(".") for v in value.split(",") if v.strip()]
    return tuple(out)


def add_figure_options(parser) -> None:
    """The ``--format``, ``--dpi`` and ``--style`` options of a command that writes figures."""
    group = parser.add_argument_group("figures")
    group.add_argument("--format", dest="formats", action="append", metavar="FMT",
                       help=f"{', '.join(FORMATS)}; repeat or comma-separate for several (default png)")
    group.add_argument("--dpi", type=int, default=DEFAULT_DPI, help=f"PNG resolution (default {DEFAULT_DPI})")
    group.add_argument("--style", choices=STYLES, default="screen",
                       help="paper: IEEE one-column (3.5 in) or two-column (7.16 in) sizes with 8 pt text")


def options_from_args(args) -> FigureOptions:
    """FigureOptions from the options of :func:`add_figure_options`. Raises FigureOptionError."""
    return FigureOptions(parse_formats(args.formats), args.dpi, args.style)
