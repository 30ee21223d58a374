"""Verdicts and captioned tables for the replication report.

Every verdict word the book prints (*reproduced*, *partly*, *not reproduced*,
*contradiction*) is computed here from the numbers by a stated rule, never typed by hand:

- :func:`verdict`, one number: *reproduced* if ``|ours − paper| ≤ rel_tol·|paper|``;
  *partly* if within ``partly_tol·|paper|``; *not reproduced* otherwise.
- :func:`trend`, a change (a ratio, a difference): *reproduced* if its direction and size
  agree (size within ``rel_tol``), *partly* if only its direction agrees, *not reproduced* if
  the direction differs.
- :func:`ranking`, an order of items: *reproduced* if the order agrees, *partly* if only the
  best item agrees, *not reproduced* otherwise.
- :func:`claim`, a yes/no claim: *reproduced* if it holds, *partly* if it holds in part,
  *not reproduced* otherwise.
- :func:`consistency`, two of the paper's own numbers that should agree: *contradiction* if
  they differ by more than ``rel_tol``, *reproduced* otherwise.
- :func:`by_construction`, a number our computation was *made* to match (an input of the
  virtual rig taken from the paper, or a target of a weight search): *consistent by
  construction* if it agrees within ``rel_tol``, *not reproduced* otherwise. Agreement
  there tests the code, not the paper.
- :func:`feasible`, a claim met by some of a searched set of designs: *feasible: k of N
  designs* if ``k ≥ 1``, *not reproduced* if none. It says the claim can be met, not that
  it was met the paper's way.

Each function takes ``expect=``: the verdict the surrounding prose was written for. If the
computed verdict differs, :class:`VerdictChanged` is raised, so a verdict that flips when a
number changes fails the notebook run (nbval) and the book build instead of leaving the prose
contradicting its table.

:func:`table` turns a :class:`pandas.DataFrame` into a captioned, numbered table: units in the
headers, no index, readable numbers (:func:`fmt`: ``1.26 × 10¹¹``), and "—" with a note
wherever a value is missing.

:func:`source` shows, folded under the cell that calls it, the code of a book helper a
reader would adapt to their own rig (what it runs, in core calls).
"""

from __future__ import annotations

import html
import math
import numbers
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .._validate import check_choice, check_integer, check_positive, check_real
from .._validate import counted as _counted

__all__ = [
    "VERDICTS",
    "Source",
    "Table",
    "VerdictChanged",
    "by_construction",
    "claim",
    "consistency",
    "counted",
    "feasible",
    "fmt",
    "ranking",
    "relative_error",
    "source",
    "table",
    "trend",
    "verdict",
]

#: The verdict words: the first three from best to worst agreement; *contradiction* judges
#: the paper's own consistency, *consistent by construction* a number the computation was
#: made to match, *feasible* (printed as "feasible: k of N designs") a claim that some of a
#: searched set of designs meet.
VERDICTS = (
    "reproduced",
    "partly",
    "not reproduced",
    "contradiction",
    "consistent by construction",
    "feasible",
)

_SUPERSCRIPT = str.maketrans("0123456789-", "⁰¹²³⁴⁵⁶⁷⁸⁹⁻")
MISSING = "—"


class VerdictChanged(AssertionError):
    """The computed verdict is not the one the surrounding prose was written for."""


def _settle(word: str, expect: str | None, detail: str) -> str:
    if expect is not None:
        expect = check_choice("expect", expect, VERDICTS)
        if word != expect:
            raise VerdictChanged(
                f"verdict is {word!r}, the text says {expect!r} ({detail}); "
                "update the prose and expect=, or find out why the number moved"
            )
    return word


def relative_error(ours: float, paper: float) -> float:
    """Relative difference ``(ours − paper) / |paper|`` (signed).

    Parameters
    ----------
    ours, paper : float
        Our number and the paper's, in the same unit; ``paper`` must not be zero.

    Returns
    -------
    float
        The signed relative error (``0.05`` means ours is 5 % above the paper's).

    Examples
    --------
    >>> relative_error(32.79, 32.8)  # doctest: +ELLIPSIS
    -0.0003...
    """
    ours = check_real("ours", ours)
    paper = check_real("paper", paper)
    if paper == 0:
        raise ValueError("paper must be non-zero for a relative error, got 0")
    return (ours - paper) / abs(paper)


def verdict(
    ours: float,
    paper: float,
    *,
    rel_tol: float,
    partly_tol: float | None = None,
    expect: str | None = None,
) -> str:
    """Verdict on one number: ours against the paper's.

    Rule: with ``e = |ours − paper| / |paper|``, *reproduced* if ``e ≤ rel_tol``, *partly* if
    ``e ≤ partly_tol``, *not reproduced* otherwise.

    Parameters
    ----------
    ours, paper : float
        Our number and the paper's, in the same unit (``paper`` non-zero).
    rel_tol : float
        Largest relative difference still called *reproduced* (the uncertainty the paper
        leaves us: its rounding, the assumptions we had to make).
    partly_tol : float, optional
        Largest relative difference called *partly* (default: no *partly* band). Must be at
        least ``rel_tol``.
    expect : str, optional
        The verdict the prose was written for; :class:`VerdictChanged` is raised if it differs.

    Returns
    -------
    str
        One of ``"reproduced"``, ``"partly"``, ``"not reproduced"``.

    Examples
    --------
    >>> verdict(32.79, 32.8, rel_tol=0.02)
    'reproduced'
    >>> verdict(205.5, 195.0, rel_tol=0.02, partly_tol=0.10)
    'partly'
    """
    rel_tol = check_positive("rel_tol", rel_tol, strict=False)
    if partly_tol is None:
        partly_tol = rel_tol
    partly_tol = check_positive("partly_tol", partly_tol, strict=False)
    if partly_tol < rel_tol:
        raise ValueError(f"partly_tol must be >= rel_tol ({rel_tol:g}), got {partly_tol:g}")
    e = abs(relative_error(ours, paper))
    word = "reproduced" if e <= rel_tol else "partly" if e <= partly_tol else "not reproduced"
    return _settle(
        word, expect, f"ours {ours:.4g}, paper {paper:.4g}, relative difference {e:.3g}"
    )


def trend(ours: float, paper: float, *, rel_tol: float, expect: str | None = None) -> str:
    """Verdict on a change (a ratio or a difference), e.g. "the RMSE falls 2× as fs falls".

    Rule: give the change as a signed number whose sign is its direction (a difference, or
    the logarithm of a ratio). *Reproduced* if ours and the paper's have the same sign and
    agree within ``rel_tol`` (relative to the paper's), *partly* if only the signs agree,
    *not reproduced* if they differ in sign (or ours is zero).

    Parameters
    ----------
    ours, paper : float
        The two changes, signed (``paper`` non-zero).
    rel_tol : float
        Largest relative difference in size still called *reproduced*.
    expect : str, optional
        The verdict the prose was written for (see :func:`verdict`).

    Returns
    -------
    str
        One of ``"reproduced"``, ``"partly"``, ``"not reproduced"``.

    Examples
    --------
    >>> import math
    >>> trend(math.log(1.4), math.log(2.3), rel_tol=0.2)  # smaller, same direction
    'partly'
    """
    rel_tol = check_positive("rel_tol", rel_tol, strict=False)
    e = relative_error(ours, paper)
    same_direction = ours * paper > 0
    if same_direction and abs(e) <= rel_tol:
        word = "reproduced"
    elif same_direction:
        word = "partly"
    else:
        word = "not reproduced"
    return _settle(word, expect, f"ours {ours:.4g}, paper {paper:.4g}")


def ranking(
    ours: Sequence[float],
    paper: Sequence[float],
    *,
    smaller_is_better: bool = True,
    expect: str | None = None,
) -> str:
    """Verdict on an ordering of items, e.g. "the chirp has the smallest RMSE".

    Rule: *reproduced* if our values put the items in the paper's order, *partly* if only the
    best item agrees, *not reproduced* otherwise.

    Parameters
    ----------
    ours, paper : sequence of float
        One value per item, the same items in the same order, at least two.
    smaller_is_better : bool
        Whether the best item is the one with the smallest value (an error) or the largest
        (a fit).
    expect : str, optional
        The verdict the prose was written for (see :func:`verdict`).

    Returns
    -------
    str
        One of ``"reproduced"``, ``"partly"``, ``"not reproduced"``.

    Examples
    --------
    >>> ranking([1.9, 3.0, 2.5], [14.3, 33.6, 29.3])
    'reproduced'
    >>> ranking([2.0, 1.5, 2.5], [14.3, 33.6, 29.3])
    'not reproduced'
    """
    ours_a = np.asarray(ours, dtype=float)
    paper_a = np.asarray(paper, dtype=float)
    if ours_a.ndim != 1 or ours_a.size < 2 or ours_a.shape != paper_a.shape:
        raise ValueError(
            "ours and paper must be 1-D with the same length >= 2, got shapes "
            f"{ours_a.shape} and {paper_a.shape}"
        )
    if not (np.all(np.isfinite(ours_a)) and np.all(np.isfinite(paper_a))):
        raise ValueError("ours and paper must be finite")
    sign = 1.0 if smaller_is_better else -1.0
    order_ours = np.argsort(sign * ours_a, kind="stable")
    order_paper = np.argsort(sign * paper_a, kind="stable")
    if np.array_equal(order_ours, order_paper):
        word = "reproduced"
    elif order_ours[0] == order_paper[0]:
        word = "partly"
    else:
        word = "not reproduced"
    return _settle(
        word, expect, f"our order {order_ours.tolist()}, paper's {order_paper.tolist()}"
    )


def claim(holds: bool, *, partly: bool = False, expect: str | None = None) -> str:
    """Verdict on a yes/no claim that the computation tests.

    Rule: *reproduced* if ``holds``, else *partly* if ``partly``, else *not reproduced*.

    Parameters
    ----------
    holds : bool
        Whether the claim holds in our computation (a comparison made in code, e.g.
        ``bool(fit_below_100 > 0.9)``).
    partly : bool
        Whether it holds in part (e.g. in shape but not in size).
    expect : str, optional
        The verdict the prose was written for (see :func:`verdict`).

    Returns
    -------
    str
        One of ``"reproduced"``, ``"partly"``, ``"not reproduced"``.

    Examples
    --------
    >>> claim(False, partly=True)
    'partly'
    """
    holds, partly = _boolean("holds", holds), _boolean("partly", partly)
    word = "reproduced" if holds else "partly" if partly else "not reproduced"
    return _settle(word, expect, f"holds={holds}, partly={partly}")


def consistency(
    implied: float, stated: float, *, rel_tol: float, expect: str | None = None
) -> str:
    """Verdict on two of the paper's own numbers that must agree.

    Rule: *contradiction* if ``|implied − stated| > rel_tol·|stated|``, *reproduced*
    otherwise. Use it where the paper states a value and another of its results implies one
    (e.g. the first mode its published A matrix has at the stated sample time, against the
    measured 32.8 Hz).

    Parameters
    ----------
    implied, stated : float
        The value another result of the paper implies, and the value it states
        (``stated`` non-zero).
    rel_tol : float
        Largest relative difference that is still agreement.
    expect : str, optional
        The verdict the prose was written for (see :func:`verdict`).

    Returns
    -------
    str
        ``"reproduced"`` or ``"contradiction"``.

    Examples
    --------
    >>> consistency(6.6, 32.8, rel_tol=0.05)
    'contradiction'
    """
    rel_tol = check_positive("rel_tol", rel_tol, strict=False)
    e = abs(relative_error(implied, stated))
    word = "contradiction" if e > rel_tol else "reproduced"
    return _settle(word, expect, f"implied {implied:.4g}, stated {stated:.4g}")


def by_construction(
    ours: float, paper: float, *, rel_tol: float, expect: str | None = None
) -> str:
    """Verdict on a number the computation was made to match.

    Rule: *consistent by construction* if ``|ours − paper| ≤ rel_tol·|paper|``, *not
    reproduced* otherwise. Use it where the paper's value went into the computation: the
    virtual rig's damping set from the published A (then the identified damping agreeing
    with the published one tests the identification, not the paper), or a target of a
    weight search (the band edge the search was told to hit).

    Parameters
    ----------
    ours, paper : float
        Our number and the paper's, same unit (``paper`` non-zero).
    rel_tol : float
        Largest relative difference that is agreement.
    expect : str, optional
        The verdict the prose was written for (see :func:`verdict`).

    Returns
    -------
    str
        ``"consistent by construction"`` or ``"not reproduced"``.

    Examples
    --------
    >>> by_construction(1.28, 1.30, rel_tol=0.05)
    'consistent by construction'
    """
    rel_tol = check_positive("rel_tol", rel_tol, strict=False)
    e = abs(relative_error(ours, paper))
    word = "consistent by construction" if e <= rel_tol else "not reproduced"
    return _settle(
        word, expect, f"ours {ours:.4g}, paper {paper:.4g}, relative difference {e:.3g}"
    )


def feasible(
    n_meeting: int, n_designs: int, *, unit: str = "designs", expect: str | None = None
) -> str:
    """Verdict on a claim that some designs of a searched set meet.

    Rule: ``"feasible: k of N designs"`` if ``k = n_meeting ≥ 1``, *not reproduced* if no
    design meets it. The count stays in the verdict: 1 of 120 designs with four knobs tuned
    to three targets shows that the claim can be met, not how robustly.

    Parameters
    ----------
    n_meeting : int
        Designs that meet the claim, ``0 ≤ n_meeting ≤ n_designs``.
    n_designs : int
        Designs searched, ``≥ 1``.
    unit : str, optional
        What was searched (default ``"designs"``).
    expect : str, optional
        ``"feasible"`` or ``"not reproduced"``: the verdict the prose was written for.

    Returns
    -------
    str
        ``"feasible: k of N <unit>"`` or ``"not reproduced"``.

    Examples
    --------
    >>> feasible(1, 120)
    'feasible: 1 of 120 designs'
    """
    n_designs = check_integer("n_designs", n_designs, minimum=1)
    n_meeting = check_integer("n_meeting", n_meeting, minimum=0)
    if n_meeting > n_designs:
        raise ValueError(f"n_meeting must be at most n_designs ({n_designs}), got {n_meeting}")
    word = "feasible" if n_meeting else "not reproduced"
    _settle(word, expect, f"{n_meeting} of {n_designs} {unit}")
    return f"feasible: {n_meeting} of {n_designs} {unit}" if n_meeting else word


def _boolean(name: str, value: Any) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a bool, got {type(value).__name__}")
    return bool(value)


def fmt(value: Any, digits: int = 3, *, sci_above: float = 1e5, sci_below: float = 1e-3) -> str:
    """Format a number for a reader: ``digits`` significant figures, powers of ten as
    ``1.26 × 10¹¹``, a typographic minus, and "—" for a missing value (None or NaN).

    Parameters
    ----------
    value : float, int, str or None
        The value; strings are returned unchanged, booleans as ``yes``/``no``.
    digits : int
        Significant figures (trailing zeros dropped, as with ``format(x, "g")``).
    sci_above, sci_below : float
        Magnitudes at or above ``sci_above`` or below ``sci_below`` (and non-zero) are shown
        as a power of ten.

    Returns
    -------
    str
        The formatted value.

    Examples
    --------
    >>> fmt(1.26e11)
    '1.26 × 10¹¹'
    >>> fmt(-0.5)
    '−0.5'
    >>> fmt(float("nan"))
    '—'
    """
    if value is None:
        return MISSING
    if isinstance(value, str):
        return value
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if not isinstance(value, numbers.Real):
        raise TypeError(f"value must be a real number, a string or None, got {type(value)}")
    x = float(value)
    if math.isnan(x):
        return MISSING
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if x != 0 and (abs(x) >= sci_above or abs(x) < sci_below):
        exponent = math.floor(math.log10(abs(x)))
        mantissa = x / 10.0**exponent
        if round(abs(mantissa), digits - 1) >= 10:
            mantissa, exponent = mantissa / 10, exponent + 1
        text = f"{mantissa:.{digits}g} × 10{str(exponent).translate(_SUPERSCRIPT)}"
    else:
        text = f"{x:.{digits}g}"
        if "e" in text:  # e.g. 12345 with 3 digits: 12300, not 1.23e+04
            exponent = math.floor(math.log10(abs(x)))
            text = f"{round(x, digits - 1 - exponent):.0f}"
    return text.replace("-", "−", 1) if text.startswith("-") else text


@dataclass(frozen=True)
class Table:
    """A captioned, numbered table ready for the book (see :func:`table`).

    In the built book it renders as a MyST ``{table}`` (numbered "Table N.k", referable
    with ``{numref}`` by its ``label``); in Jupyter as an HTML table with the same caption.

    Attributes
    ----------
    header : tuple of str
        Column headings (with units).
    rows : tuple of tuple of str
        The formatted cells.
    caption : str
        The caption (MyST inline markup and ``$...$`` maths allowed).
    label : str
        The reference label.
    note : str or None
        A note printed below the table (what "—" means), or None.
    align : tuple of str
        ``"left"`` or ``"right"`` per column.
    """

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str
    label: str
    note: str | None
    align: tuple[str, ...]

    def to_markdown(self) -> str:
        """The table as a MyST ``{table}`` directive (caption, label, alignment)."""
        rule = {"left": ":---", "right": "---:"}

        def line(cells: Sequence[str]) -> str:
            return "| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |"

        body = [line(self.header), line([rule[a] for a in self.align])]
        body += [line(r) for r in self.rows]
        # a colon fence: a backtick fence's info string may not hold the caption's roles
        text = f":::{{table}} {self.caption}\n:name: {self.label}\n\n" + "\n".join(body)
        text += "\n:::\n"
        if self.note:
            text += f"\n{MISSING} = {self.note}\n"
        return text

    def _repr_markdown_(self) -> str:
        return self.to_markdown()

    def _repr_html_(self) -> str:
        esc = html.escape
        style = {"left": "text-align:left", "right": "text-align:right"}
        head = "".join(
            f'<th style="{style[a]}">{esc(h)}</th>'
            for h, a in zip(self.header, self.align, strict=True)
        )
        rows = "".join(
            "<tr>"
            + "".join(
                f'<td style="{style[a]}">{esc(c)}</td>' for c, a in zip(r, self.align, strict=True)
            )
            + "</tr>"
            for r in self.rows
        )
        note = f"<p>{MISSING} = {esc(self.note)}</p>" if self.note else ""
        return (
            f'<table id="{esc(self.label)}"><caption>{esc(self.caption)}</caption>'
            f"<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>{note}"
        )

    def __repr__(self) -> str:
        return f"<Table {self.label}: {len(self.rows)} rows × {len(self.header)} columns>"


def table(
    frame: pd.DataFrame,
    *,
    caption: str,
    label: str,
    digits: int | Mapping[str, int] = 3,
    formats: Mapping[str, Callable[[Any], str] | str] | None = None,
    missing: str | None = None,
) -> Table:
    """Make a captioned table from a DataFrame: no index, readable numbers, "—" for NaN.

    Parameters
    ----------
    frame : pandas.DataFrame
        The table. A named or non-default index becomes the first column (the book shows no
        pandas index); put units in the column names, e.g. ``"f1 (Hz)"``.
    caption : str
        The caption (one line; MyST inline markup and ``$...$`` maths allowed).
    label : str
        The reference label, e.g. ``"tab-table1"`` (refer with ``{numref}`tab-table1```).
    digits : int or mapping of str to int
        Significant figures for numeric cells (see :func:`fmt`), for all columns or per
        column name (others default to 3).
    formats : mapping of str to callable or str, optional
        Per-column formatter: a function of the cell value, or a format spec such as
        ``".1f"``. Missing values still show as "—".
    missing : str, optional
        What a missing value (NaN, None) means, printed below the table after "—". Required
        when any cell is missing: a "—" is never left unexplained.

    Returns
    -------
    Table
        Renders as a numbered MyST table in the book and as HTML in Jupyter.

    Examples
    --------
    >>> import pandas as pd
    >>> t = table(pd.DataFrame({"E (Pa)": [1.93e11]}), caption="Steel.", label="tab-steel")
    >>> t.rows
    (('1.93 × 10¹¹',),)
    """
    if not isinstance(frame, pd.DataFrame):
        raise TypeError(f"frame must be a pandas DataFrame, got {type(frame).__name__}")
    for name, value in (("caption", caption), ("label", label)):
        if not isinstance(value, str) or not value.strip() or "\n" in value:
            raise ValueError(f"{name} must be a non-empty one-line string, got {value!r}")
    if not isinstance(frame.index, pd.RangeIndex) or frame.index.name is not None:
        frame = frame.reset_index()
    formats = dict(formats or {})
    unknown = set(formats) - {str(c) for c in frame.columns}
    if unknown:
        raise ValueError(f"formats names columns that are not in frame: {sorted(unknown)}")

    def digits_for(column: str) -> int:
        return digits.get(column, 3) if isinstance(digits, Mapping) else digits

    header = tuple(str(c) for c in frame.columns)
    rows = []
    any_missing = False
    for record in frame.itertuples(index=False, name=None):
        cells = []
        for column, value in zip(header, record, strict=True):
            is_missing = value is None or (isinstance(value, float) and math.isnan(value))
            any_missing |= is_missing
            spec = formats.get(column)
            if is_missing:
                cells.append(MISSING)
            elif callable(spec):
                cells.append(str(spec(value)))
            elif isinstance(spec, str):
                cells.append(format(value, spec).replace("-", "−"))
            else:
                cells.append(fmt(value, digits_for(column)))
        rows.append(tuple(cells))
    if any_missing and not missing:
        raise ValueError("frame has missing values: say what '—' means with missing=")
    align = tuple(
        "right"
        if pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c])
        else "left"
        for c in frame.columns
    )
    return Table(
        header=header,
        rows=tuple(rows),
        caption=caption.strip(),
        label=label.strip(),
        note=missing if any_missing else None,
        align=align,
    )


def counted(count: int, singular: str, plural: str | None = None) -> str:
    """A count and its noun as prose writes them, for glued text: "1 pole", "3 poles".

    Parameters
    ----------
    count : int
        How many (0 or more).
    singular : str
        The noun for one.
    plural : str, optional
        The noun for any other count; default `singular` + "s".

    Returns
    -------
    str

    Examples
    --------
    >>> counted(1, "pole"), counted(2, "pole"), counted(0, "matrix", "matrices")
    ('1 pole', '2 poles', '0 matrices')
    """
    return _counted(check_integer("count", count, minimum=0), singular, plural)


@dataclass(frozen=True)
class Source:
    """The code of a function, shown folded (:func:`source`).

    Parameters
    ----------
    name : str
        The function's name as a chapter calls it (``"protocol.identification_trial"``).
    code : str
        Its source.
    note : str
        The text after the name in the fold's title.
    """

    name: str
    code: str
    note: str

    def _repr_html_(self) -> str:
        from pygments import highlight
        from pygments.formatters import HtmlFormatter
        from pygments.lexers import PythonLexer

        code = highlight(self.code, PythonLexer(), HtmlFormatter(cssclass="highlight"))
        return (
            '<details class="cvib-source"><summary>The code of <code>'
            f"{html.escape(self.name)}</code>: {html.escape(self.note)}</summary>"
            f'<div class="highlight-python notranslate">{code}</div></details>'
        )

    def __repr__(self) -> str:
        lines = len(self.code.rstrip().splitlines())
        return f"The code of {self.name} ({self.note}): {lines} lines, in .code"


def source(function: Callable[..., Any], note: str = "what to adapt to your rig") -> Source:
    """A book helper's own code, to show folded where a chapter calls it.

    A chapter that calls a helper of :mod:`cvib.book` to run a step (excite the virtual rig,
    identify, design) shows with it the helper's code, so a reader who copies the chapter
    sees the core calls to adapt to their own rig, without reading the package.

    Parameters
    ----------
    function : callable
        The helper, e.g. :func:`cvib.book.protocol.identification_trial`.
    note : str
        The text after its name in the fold's title.

    Returns
    -------
    Source
        Displayed as a folded, highlighted block in a notebook; its ``code`` is the text.

    Examples
    --------
    >>> from cvib.book import protocol, report
    >>> shown = report.source(protocol.first_mode_hz)
    >>> shown.name, "def first_mode_hz" in shown.code
    ('protocol.first_mode_hz', True)
    """
    import inspect

    if not callable(function):
        raise ValueError(f"function must be a function of cvib.book, got {function!r}")
    module = function.__module__.removeprefix("cvib.book.")
    return Source(f"{module}.{function.__qualname__}", inspect.getsource(function), note)
