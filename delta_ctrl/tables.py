"""Result tables and report sections: one source for the CLI's text, the report and the notebooks.

Every result object of the workbench (:class:`~delta_ctrl.bounds.Bounds`,
:class:`~delta_ctrl.certificate.Certificate`, :class:`~delta_ctrl.compare.Comparison`,
:class:`~delta_ctrl.trajectory.Trajectory`, ...) gives its tables as :class:`Table`
objects: structured rows of values with typed columns (name, unit, number format). The
three front ends only render them:

- the CLI prints :meth:`Table.text` (aligned plain text);
- the report renders the rows as HTML (:func:`delta_ctrl.report.render_html`);
- a notebook shows a table as HTML through :meth:`Table._repr_html_`, or prints it.

A report section is a :class:`Section`: a heading and a list of blocks
(:class:`Heading`, :class:`Paragraph`, :class:`Bullets`, :class:`Table`,
:class:`Figure`). A module that contributes a section to the report writes one function
``section(study) -> Section`` (computation in its own result object, the blocks built from
that object's rows, figures and text) and adds it to :data:`delta_ctrl.report.SECTIONS`;
the renderer does the rest. :meth:`Section.text` renders the same blocks for a terminal.

Formatting choices written down here: numbers take their column's format (``.4g`` unless
the column says otherwise); ``True``/``False`` read "yes"/"no"; a missing value (None or
NaN) reads "n/a", so that no cell of a table is ever empty.
"""

from __future__ import annotations

import html
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

__all__ = [
    "Column",
    "Cell",
    "Table",
    "Heading",
    "Paragraph",
    "Bullets",
    "Figure",
    "Block",
    "count_text",
    "Section",
    "format_value",
    "MISSING",
]

#: How a missing value (None, NaN) reads in a cell.
MISSING = "n/a"


def format_value(v: Any, fmt: str = ".4g") -> str:
    """A value as cell text: numbers with ``fmt``, booleans as yes/no, None and NaN as :data:`MISSING`.

    Parameters
    ----------
    v : Any
        The value.
    fmt : str, optional
        Format spec of numbers (default ``".4g"``).

    Returns
    -------
    str
        Never empty.
    """
    if v is None:
        return MISSING
    if isinstance(v, Cell):
        return v.text if v.text else MISSING
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v)) if fmt in (".4g", "d", "") else format(int(v), fmt)
    if isinstance(v, (float, np.floating)):
        x = float(v)
        if math.isnan(x):
            return MISSING
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return format(x, fmt)
    text = str(v)
    return text if text.strip() else MISSING


@dataclass(frozen=True)
class Column:
    """One column of a :class:`Table`."""

    name: str
    """Header text."""
    unit: str = ""
    """SI unit of the column's numbers, shown in the header as ``name [unit]``."""
    fmt: str = ".4g"
    """Format spec of the column's numbers."""

    @property
    def header(self) -> str:
        """``name [unit]`` (or the name alone)."""
        return f"{self.name} [{self.unit}]" if self.unit else self.name


@dataclass(frozen=True)
class Cell:
    """A cell given as text, with an optional status (``"ok"`` or ``"fail"``, coloured in HTML)."""

    text: str
    """What the cell reads."""
    status: str = ""
    """``""``, ``"ok"`` or ``"fail"``."""
    numeric: bool = False
    """Right-align it as a number."""


def count_text(n: int) -> str:
    """A sample count as people write it: ``10^6`` and ``2^13`` for powers of ten and two (>= 1000),
    else the integer (never ``1e+06``).

    Parameters
    ----------
    n : int
        The count (e.g. Sobol samples), >= 0.

    Returns
    -------
    str
        ``"10^6"``, ``"2^13"`` or the decimal integer.
    """
    n = int(n)
    if n >= 1000:
        k = round(math.log10(n))
        if 10**k == n:
            return f"10^{k}"
        if n & (n - 1) == 0:
            return f"2^{n.bit_length() - 1}"
    return str(n)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


@dataclass(frozen=True)
class Table:
    """A table of results: typed columns and rows of values (numbers, text, :class:`Cell`).

    The rows keep the values (not their text), so that tests and notebooks can read them;
    :meth:`cells` gives the text every renderer shows.
    """

    columns: tuple[Column, ...]
    """The columns."""
    rows: tuple[tuple[Any, ...], ...]
    """The rows, one value per column."""
    title: str = ""
    """What the table shows (the report's text before it; the CLI's first line)."""
    notes: tuple[str, ...] = ()
    """Sentences under the table."""
    compact: bool = False
    """Small type, one line per row (wide tables such as the sensitivity's)."""

    #: Rows above which a table may break across pages (its header repeats).
    LONG = 16

    def __post_init__(self) -> None:
        cols = tuple(c if isinstance(c, Column) else Column(str(c)) for c in self.columns)
        object.__setattr__(self, "columns", cols)
        object.__setattr__(self, "rows", tuple(tuple(r) for r in self.rows))
        object.__setattr__(self, "notes", tuple(self.notes))
        for r in self.rows:
            if len(r) != len(cols):
                raise ValueError(f"table {self.title!r}: a row has {len(r)} values for {len(cols)} columns")

    @property
    def headers(self) -> list[str]:
        """The column headers, with units."""
        return [c.header for c in self.columns]

    def cells(self) -> list[list[str]]:
        """Every cell as text (never empty; see :func:`format_value`).

        Returns
        -------
        list[list[str]]
            One list per row, one string per column.
        """
        return [[format_value(v, c.fmt) for v, c in zip(row, self.columns)] for row in self.rows]

    def numeric(self) -> list[list[bool]]:
        """Which cells are numbers (right-aligned).

        Returns
        -------
        list[list[bool]]
            One list per row, one flag per column.
        """
        return [[_is_number(v) or (isinstance(v, Cell) and v.numeric) for v in row] for row in self.rows]

    def column(self, name: str) -> list[Any]:
        """The values of the column called ``name``.

        Parameters
        ----------
        name : str
            A column's name.

        Returns
        -------
        list[Any]
            One value per row.
        """
        k = [c.name for c in self.columns].index(name)
        return [r[k] for r in self.rows]

    def records(self) -> list[dict[str, Any]]:
        """The rows as dicts keyed by column name (values, not text).

        Returns
        -------
        list[dict[str, Any]]
            One dict per row.
        """
        return [{c.name: (v.text if isinstance(v, Cell) else v) for c, v in zip(self.columns, r)} for r in self.rows]

    def text(self) -> str:
        """The table as aligned plain text: title, header, rule, rows (numbers right-aligned), notes.

        Returns
        -------
        str
            The lines joined by newlines.
        """
        cells = self.cells()
        nums = self.numeric()
        heads = self.headers
        widths = [len(h) for h in heads]
        for row in cells:
            for k, c in enumerate(row):
                widths[k] = max(widths[k], len(c))
        lines = [self.title] if self.title else []
        lines.append("  ".join(h.ljust(widths[k]) for k, h in enumerate(heads)).rstrip())
        lines.append("  ".join("-" * w for w in widths))
        for row, isnum in zip(cells, nums):
            lines.append("  ".join(c.rjust(widths[k]) if isnum[k] else c.ljust(widths[k])
                                   for k, c in enumerate(row)).rstrip())
        lines.extend(self.notes)
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.text()

    def html(self) -> str:
        """The table as an HTML ``<table>`` (escaped; numbers right-aligned), title and notes around it.

        Returns
        -------
        str
            An HTML fragment.
        """
        out = []
        if self.title:
            out.append(f'<p class="table-title">{html.escape(self.title)}</p>')
        classes = " ".join(c for c in ("compact" if self.compact else "", "long" if len(self.rows) > self.LONG else "")
                           if c)
        out.append((f'<table class="{classes}">' if classes else "<table>") + "<thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in self.headers)
                   + "</tr></thead><tbody>")
        for row, cells, nums in zip(self.rows, self.cells(), self.numeric()):
            out.append("<tr>")
            for col, v, c, isnum in zip(self.columns, row, cells, nums):
                cls = " ".join(x for x in ("num" if isnum else "", "unit" if col.name == "unit" else "",
                                           v.status if isinstance(v, Cell) else "") if x)
                out.append(f'<td class="{cls}">{html.escape(c)}</td>' if cls else f"<td>{html.escape(c)}</td>")
            out.append("</tr>")
        out.append("</tbody></table>")
        if self.notes:
            out.append('<ul class="note">' + "".join(f"<li>{html.escape(n)}</li>" for n in self.notes) + "</ul>")
        return "".join(out)

    def _repr_html_(self) -> str:  # Jupyter
        return self.html()


@dataclass(frozen=True)
class Heading:
    """A sub-heading inside a section."""

    text: str


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text; ``kind`` ``"note"`` (small), ``"ok"`` or ``"fail"`` (a verdict)."""

    text: str
    kind: str = ""


@dataclass(frozen=True)
class Bullets:
    """A list of sentences, one item each."""

    items: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "items", tuple(self.items))


@dataclass(frozen=True)
class Figure:
    """A figure: ``make()`` returns a matplotlib figure (drawn only when rendered), with a caption."""

    make: Callable[[], Any]
    caption: str
    wide: bool = False
    """Give it the full page height allowance (otherwise two figures share a page)."""


Block = Union[Heading, Paragraph, Bullets, Table, Figure]


@dataclass
class Section:
    """A section of the report: an anchor, a heading and its blocks, in order."""

    anchor: str
    """The HTML id (letters, digits, dashes)."""
    heading: str
    """The heading."""
    blocks: list[Block] = field(default_factory=list)

    def add(self, *blocks: Block | Iterable[Block]) -> "Section":
        """Append blocks (or iterables of blocks); returns self.

        Parameters
        ----------
        *blocks : Block | Iterable[Block]
            Paragraphs, tables, figures, headings (or iterables of them), in order.

        Returns
        -------
        Section
            ``self``, for chaining.
        """
        for b in blocks:
            if isinstance(b, (Heading, Paragraph, Bullets, Table, Figure)):
                self.blocks.append(b)
            else:
                self.blocks.extend(b)
        return self

    def tables(self) -> list[Table]:
        """The section's tables.

        Returns
        -------
        list[Table]
            In order.
        """
        return [b for b in self.blocks if isinstance(b, Table)]

    def figures(self) -> list[Figure]:
        """The section's figures.

        Returns
        -------
        list[Figure]
            In order.
        """
        return [b for b in self.blocks if isinstance(b, Figure)]

    def text(self) -> str:
        """The section as plain text (figures by their caption).

        Returns
        -------
        str
            Heading, paragraphs and tables as text, several lines.
        """
        out = [self.heading, "=" * len(self.heading)]
        for b in self.blocks:
            if isinstance(b, Heading):
                out += ["", b.text, "-" * len(b.text)]
            elif isinstance(b, Paragraph):
                out += ["", b.text]
            elif isinstance(b, Bullets):
                out += [""] + [f"- {i}" for i in b.items]
            elif isinstance(b, Table):
                out += ["", b.text()]
            else:
                out += ["", f"[figure] {b.caption}"]
        return "\n".join(out)

    def __str__(self) -> str:
        return self.text()


def join_nonempty(parts: Sequence[str], sep: str = " ") -> str:
    """``parts`` without empty strings, joined by ``sep``."""
    return sep.join(p for p in parts if p)
