"""An explorer for your own data: a CSV file in, a checked model and an exported controller out.

The computation and the widget are separate. :func:`record_from_csv` reads the bytes of an
uploaded CSV file into a :class:`cvib.records.Record` (through :func:`cvib.load_record`, so
every check and message is the loader's); :func:`analyse` runs the measured-data path on a
record, the same steps as the chapter "Your own structure":

    record ──detrend, split──► FRF + coherence (h1_estimate) ──n4sid (defaults)──►
    held-out fit, residual_test, modal_table ──design_for_budget──► margins, |S| ──►
    export_controller ("json", "c")

and returns an :class:`OwnDataAnalysis`; :func:`figure` and :func:`summary_table` show it.
:func:`own_data_explorer` puts the steps behind a ``FileUpload`` widget (ipywidgets is
imported inside it). Like the book's other explorers (:mod:`cvib.book.widgets`), every
value a control can set is clamped to a safe range, and every update runs inside one guard:
a bad file or a failed step shows a message and never raises into the log.

Examples
--------
>>> import numpy as np
>>> from cvib.book.own_data import csv_columns
>>> csv_columns(b"t,force,accel\\n0,1,2\\n")
['t', 'force', 'accel']
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import html
import io
import math
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .. import analysis, budgets, export, loop, records, subspace, validation
from .._validate import counted
from ..records import Record

__all__ = [
    "OwnDataAnalysis",
    "analyse",
    "csv_columns",
    "default_disturbance_hz",
    "figure",
    "own_data_explorer",
    "record_from_csv",
    "report_html",
    "summary_table",
]

#: Share of the record used for identification (the rest validates), and its clamp range.
FRACTION = 0.6
FRACTION_RANGE = (0.3, 0.9)

#: The largest CSV file the explorer reads (bytes); a larger one gets a message.
MAX_UPLOAD_BYTES = 20_000_000

#: Points on the frequency grid of |S|, 0 to Nyquist.
N_POINTS = 1001

#: Width of the explorer's sliders, description included: at the default width a long
#: description leaves the track a few pixels in the browser.
SLIDER_WIDTH = "480px"


def _clamp(name: str, value: Any, lo: float, hi: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return min(max(x, lo), hi)


# ------------------------------------------------------------------------------ reading
def csv_columns(content: bytes) -> list[str]:
    """The column names in the header line of a CSV file.

    Parameters
    ----------
    content : bytes
        The file's bytes (UTF-8, a byte-order mark allowed); separator comma, semicolon
        or tab, as :func:`cvib.load_record` guesses it.

    Returns
    -------
    list of str

    Raises
    ------
    ValueError
        Empty content, bytes that are not UTF-8 text, or a header with fewer than two
        columns.

    Examples
    --------
    >>> from cvib.book.own_data import csv_columns
    >>> csv_columns(b"u;y\\n1;2\\n")
    ['u', 'y']
    """
    if not isinstance(content, bytes | bytearray | memoryview):
        raise TypeError(f"content must be bytes, got {type(content).__name__}")
    content = bytes(content)
    if not content.strip():
        raise ValueError("the file is empty: expected a header line and one sample per line")
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"the file is not UTF-8 text (byte {exc.start}): expected a CSV file"
        ) from None
    head = text.splitlines()[0]
    try:
        dialect = csv.Sniffer().sniff(head, delimiters=",;\t")
        sep = dialect.delimiter
    except csv.Error:
        sep = ","
    names = [c.strip() for c in next(csv.reader([head], delimiter=sep))]
    if len(names) < 2:
        raise ValueError(
            f"the header line {head[:60]!r} names {counted(len(names), 'column')}: expected at "
            "least "
            "an input and an output, separated by commas, semicolons or tabs"
        )
    return names


def record_from_csv(
    content: bytes,
    *,
    u: str,
    y: str,
    fs: float | None = None,
    time: str | None = None,
    name: str = "upload.csv",
) -> Record:
    """A record from the bytes of a CSV file, checked by :func:`cvib.load_record`.

    The bytes are written to a temporary directory that is removed at once (nothing is
    written anywhere else), and read with :func:`cvib.load_record`; its errors name the
    column and the row.

    Parameters
    ----------
    content : bytes
        The CSV file (a header line, then one sample per line).
    u, y : str
        The input and output columns.
    fs : float, optional
        Sample rate in Hz; required unless `time` is given.
    time : str, optional
        The time column (s).
    name : str, default "upload.csv"
        The file's name, used in messages.

    Returns
    -------
    Record
        Single input, single output.

    Raises
    ------
    ValueError
        Everything :func:`cvib.load_record` refuses, a file larger than
        :data:`MAX_UPLOAD_BYTES`, ``u == y``, neither `fs` nor `time`.

    Warns
    -----
    UserWarning
        What :func:`cvib.load_record` warns about (a sample rate too low for a resonance,
        ...), naming `name` rather than the temporary file.

    Examples
    --------
    >>> import numpy as np
    >>> from cvib.book.own_data import record_from_csv
    >>> rows = "\\n".join(f"{np.sin(k):.6f},{np.cos(k):.6f}" for k in range(50))
    >>> rec = record_from_csv(("force,accel\\n" + rows).encode(), u="force", y="accel",
    ...                       fs=100.0)
    >>> len(rec), rec.fs, rec.input_names
    (50, 100.0, ('force',))
    """
    content = bytes(content)
    if len(content) > MAX_UPLOAD_BYTES:
        raise ValueError(
            f"{name} has {len(content)} bytes, more than the explorer reads "
            f"({MAX_UPLOAD_BYTES}); use cvib.load_record on it directly"
        )
    csv_columns(content)
    if u == y:
        raise ValueError(f"u and y must be different columns, got {u!r} twice")
    if fs is None and time is None:
        raise ValueError("give the sample rate fs (Hz) or the time column")
    dt = None if fs is None else 1.0 / _clamp("fs", fs, 1e-9, 1e12)
    stem = Path(str(name)).name or "upload.csv"
    if not stem.lower().endswith(".csv"):
        stem += ".csv"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / stem
        path.write_bytes(content)
        # name the upload, not the temporary path, in errors and warnings alike
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rec = records.load_record(path, u=u, y=y, dt=dt, time=time)
            except ValueError as exc:
                raise ValueError(str(exc).replace(str(path), stem)) from None
    for w in caught:
        warnings.warn(str(w.message).replace(str(path), stem), w.category, stacklevel=2)
    return rec


# ------------------------------------------------------------------------------ analysis
@dataclass(frozen=True, eq=False)
class OwnDataAnalysis:
    """The measured-data path run on one record (:func:`analyse`).

    Attributes
    ----------
    record, identification, validation : Record
        The detrended record and its two parts.
    frf : cvib.analysis.FRFEstimate
        H1 estimate and coherence on the identification part.
    fit : cvib.subspace.IdentifiedModel
        The model (n4sid's defaults unless an order was given).
    validation_fit : float
        Simulation fit on the validation part, per cent (initial state fitted).
    residuals : cvib.validation.ResidualTest
        The residual test on the validation part.
    modes : pandas.DataFrame
        :func:`cvib.modal_table` of the model.
    budget : cvib.budgets.BudgetDesign or None
        The design from the budget (None if it failed: see :attr:`design_error`).
    design_error : str
        Why there is no design ("" when there is one).
    margins : cvib.loop.Margins or None
    f_hz, s_abs : numpy.ndarray
        Frequency grid (Hz) and ``|S|`` of the design on it (empty without a design).
    u_peak, disturbance_hz, disturbance_amplitude : float
        The budget (input unit), the disturbance frequency (Hz) and its open-loop
        amplitude at the sensor (output unit) that the design used.
    controller_json, controller_c : str
        The exported controller ("" without a design).
    notes : tuple of str
        Warnings raised on the way (loader, n4sid, design), for the reader.
    """

    record: Record
    identification: Record
    validation: Record
    frf: Any = field(repr=False)
    fit: subspace.IdentifiedModel = field(repr=False)
    validation_fit: float
    residuals: validation.ResidualTest = field(repr=False)
    modes: pd.DataFrame = field(repr=False)
    budget: budgets.BudgetDesign | None = field(repr=False)
    design_error: str
    margins: loop.Margins | None
    f_hz: np.ndarray = field(repr=False)
    s_abs: np.ndarray = field(repr=False)
    u_peak: float
    disturbance_hz: float
    disturbance_amplitude: float
    controller_json: str = field(repr=False)
    controller_c: str = field(repr=False)
    notes: tuple[str, ...] = ()


def default_disturbance_hz(record: Record | Any) -> float:
    """The frequency to design against when none is given: the record's strongest resonance.

    The first of :meth:`cvib.records.Record.resonances_hz` (sorted by prominence), or else
    the peak of the H1 magnitude where the coherence is at least 0.5 (the whole band if
    nowhere), in Hz.

    Parameters
    ----------
    record : Record or cvib.sim.rig.RigRecord
        Single input, single output (a record of the virtual rig, or any object with a
        ``to_record()`` method, is converted first).

    Returns
    -------
    float
        Hz, strictly between 0 and Nyquist.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.records import Record
    >>> from cvib.book.own_data import default_disturbance_hz
    >>> wn = 2 * np.pi * 12.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.02 * wn, wn**2])).sample(0.01)
    >>> u = np.random.default_rng(0).standard_normal(4000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> round(default_disturbance_hz(Record.from_arrays(u, y, dt=0.01)))
    12
    """
    record = records.as_record(record, name="record")
    peaks = record.resonances_hz()
    if peaks:
        return float(peaks[0])
    frf = analysis.h1_estimate(record.u[:, 0], record.y[:, 0], dt=record.dt)
    mag = np.abs(frf.response)
    ok = (frf.coherence >= 0.5) & (frf.f_hz > 0) & (frf.f_hz < 0.5 * record.fs)
    if not np.any(ok):
        ok = (frf.f_hz > 0) & (frf.f_hz < 0.5 * record.fs)
    idx = np.flatnonzero(ok)
    return float(frf.f_hz[idx[np.argmax(mag[idx])]])


def analyse(
    record: Record | Any,
    *,
    fraction: float = FRACTION,
    order: int | None = None,
    u_peak: float | None = None,
    disturbance_hz: float | None = None,
    disturbance_amplitude: float | None = None,
    max_sensitivity: float = budgets.MAX_SENSITIVITY,
) -> OwnDataAnalysis:
    """Run the measured-data path on a single-input single-output record.

    Steps: remove the means; split (`fraction` identifies, the rest validates); H1 and
    coherence; :func:`cvib.n4sid` with its defaults (or `order`); held-out simulation fit,
    :func:`cvib.residual_test` and :func:`cvib.modal_table` on the validation part;
    :func:`cvib.design_for_budget` with ``V`` the residual variance; margins, ``|S|``, and
    the controller exported as JSON and C. A design that fails is reported
    (:attr:`OwnDataAnalysis.design_error`), not raised: the model and its checks stand.

    Parameters
    ----------
    record : Record or cvib.sim.rig.RigRecord
        Single input, single output; a record of the virtual rig (or any object with a
        ``to_record()`` method) is converted first (:func:`cvib.records.as_record`).
    fraction : float, default 0.6
        Share of the samples for identification; clamped to ``[0.3, 0.9]``.
    order : int, optional
        Model order (default: n4sid chooses); clamped to ``[1, 40]``.
    u_peak : float, optional
        Peak command budget (input unit; e.g. the amplifier's voltage limit over its
        gain); default the largest ``|u|`` of the record, the peak the experiment itself
        applied.
    disturbance_hz : float, optional
        Frequency of the expected disturbance, Hz (default
        :func:`default_disturbance_hz`); clamped into ``(0, Nyquist)``.
    disturbance_amplitude : float, optional
        Its open-loop amplitude at the sensor (output unit); default ``√2`` times the RMS
        of the validation part's output (a sinusoid as strong as the measured response).
    max_sensitivity : float, default 2.0
        Bound on the peak of ``|S|``; clamped to ``[1.1, 10]``.

    Returns
    -------
    OwnDataAnalysis

    Raises
    ------
    TypeError
        `record` neither a Record nor an object with a ``to_record()`` method.
    ValueError
        A record that is not SISO; whatever n4sid or residual_test refuse.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.records import Record
    >>> from cvib.book.own_data import analyse
    >>> wn = 2 * np.pi * 12.0
    >>> plant = control.ss(control.tf([wn**2], [1, 0.04 * wn, wn**2])).sample(0.01)
    >>> rng = np.random.default_rng(1)
    >>> u = rng.standard_normal(3000)
    >>> y = control.forced_response(plant, U=u).outputs + 0.02 * rng.standard_normal(3000)
    >>> a = analyse(Record.from_arrays(u, y, dt=0.01))
    >>> a.fit.order, a.residuals.passed, a.validation_fit > 95, a.budget is not None
    (2, True, True, True)
    """
    record = records.as_record(record, name="record")
    if record.n_inputs != 1 or record.n_outputs != 1:
        raise ValueError(
            f"record must have one input and one output, got {record.n_inputs} and "
            f"{record.n_outputs}: pick one of each"
        )
    fraction = _clamp("fraction", fraction, *FRACTION_RANGE)
    s_max = _clamp("max_sensitivity", max_sensitivity, 1.1, 10.0)
    notes: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rec = record.detrend()
        ident, valid = rec.split(fraction)
        frf = analysis.h1_estimate(ident.u[:, 0], ident.y[:, 0], dt=rec.dt)
        if order is None:
            fit = subspace.n4sid(ident.u, ident.y, dt=rec.dt)
        else:
            n = int(_clamp("order", order, 1, 40))
            fit = subspace.n4sid(ident.u, ident.y, n, dt=rec.dt)
        vfit = float(fit.fit_percent(valid.u, valid.y))
        resid = validation.residual_test(fit, valid.u, valid.y)
        modes = analysis.modal_table(fit.model)
        nyq = 0.5 * rec.fs
        f_d = default_disturbance_hz(rec) if disturbance_hz is None else disturbance_hz
        f_d = _clamp("disturbance_hz", f_d, 1e-3 * nyq, 0.999 * nyq)
        amp = (
            math.sqrt(2.0) * float(np.std(valid.y))
            if disturbance_amplitude is None
            else _clamp("disturbance_amplitude", disturbance_amplitude, 1e-300, 1e300)
        )
        budget_u = (
            float(np.max(np.abs(rec.u)))
            if u_peak is None
            else _clamp("u_peak", u_peak, 1e-300, 1e300)
        )
        noise = float(np.real(resid.residual_covariance[0, 0]))
        # the models of orders ±2 that fit the held-out part as well: the loop must hold
        # on them too (cvib.design_for_budget's check_models)
        near = validation.neighbouring_models(fit, ident.u, ident.y, valid.u, valid.y)
        try:
            b = budgets.design_for_budget(
                fit,
                u_peak=budget_u,
                disturbance_hz=f_d,
                disturbance_amplitude=amp,
                noise_variance=noise,
                max_sensitivity=s_max,
                check_models=near,
            )
            error = ""
        except (ValueError, np.linalg.LinAlgError) as exc:
            b, error = None, str(exc)
        if b is not None:
            m = loop.margins(b.design)
            f = np.linspace(0.0, nyq, N_POINTS)
            s = np.abs(loop.sensitivity(b.design, f))
            try:  # the export checks the loop with the delay again, and may refuse it
                js = export.export_controller(b.design, "json")
                c = export.export_controller(b.design, "c")
            except ValueError as exc:
                js, c, error = "", "", f"not exported: {exc}"
        else:
            m, f, s, js, c = None, np.zeros(0), np.zeros(0), "", ""
    for w in caught:
        text = str(w.message)
        if text not in notes:
            notes.append(text)
    return OwnDataAnalysis(
        record=rec,
        identification=ident,
        validation=valid,
        frf=frf,
        fit=fit,
        validation_fit=vfit,
        residuals=resid,
        modes=modes,
        budget=b,
        design_error=error,
        margins=m,
        f_hz=f,
        s_abs=s,
        u_peak=budget_u,
        disturbance_hz=f_d,
        disturbance_amplitude=amp,
        controller_json=js,
        controller_c=c,
        notes=tuple(notes),
    )


def summary_table(result: OwnDataAnalysis) -> pd.DataFrame:
    """The analysis in one table: quantity, value, unit.

    Parameters
    ----------
    result : OwnDataAnalysis

    Returns
    -------
    pandas.DataFrame
        Columns ``quantity``, ``value`` (str), ``unit``; ``u`` and ``y`` stand for the
        record's input and output units.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.records import Record
    >>> from cvib.book.own_data import analyse, summary_table
    >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 0.01)
    >>> u = np.random.default_rng(2).standard_normal(1000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> y = y + 0.05 * np.random.default_rng(3).standard_normal(1000)
    >>> summary_table(analyse(Record.from_arrays(u, y, dt=0.01)))["quantity"].iloc[0]
    'samples (identification / validation)'
    """
    r, b, m = result.residuals, result.budget, result.margins
    verdict = {True: "passes", False: "fails"}
    rows = [
        (
            "samples (identification / validation)",
            f"{len(result.identification)} / {len(result.validation)}",
            "—",
        ),
        ("sample rate", f"{result.record.fs:.4g}", "Hz"),
        ("model order (n4sid)", f"{result.fit.order}", "—"),
        ("held-out simulation fit", f"{result.validation_fit:.1f}", "%"),
        ("whiteness (Ljung–Box)", verdict[bool(r.white)], "—"),
        ("independence of past inputs", verdict[bool(r.independent)], "—"),
        (
            "noise variance V (residuals)",
            f"{float(np.real(r.residual_covariance[0, 0])):.3g}",
            "y²",
        ),
        ("command budget (peak)", f"{result.u_peak:.3g}", "u"),
        ("disturbance frequency", f"{result.disturbance_hz:.4g}", "Hz"),
        ("disturbance amplitude at the sensor", f"{result.disturbance_amplitude:.3g}", "y"),
    ]
    if b is None:
        rows.append(("design", f"none: {result.design_error}", "—"))
    else:
        rows += [
            ("ρ (R = ρ / budget²)", f"{b.rho:.3g}", "—"),
            ("limited by", b.limited_by, "—"),
            ("command peak", f"{b.u_peak:.3g}", "u"),
        ]
        if m.stable:  # |S| only of a loop that settles
            rows += [
                ("|S| at the disturbance", f"{b.s_at_disturbance:.3g}", "—"),
                ("peak |S|", f"{b.s_peak:.3g}", "—"),
            ]
        rows += _margin_rows(m)
        rows.append(("controller order", f"{b.design.controller.nstates}", "—"))
    return pd.DataFrame(rows, columns=["quantity", "value", "unit"])


def _margin_rows(m: loop.Margins) -> list[tuple[str, str, str]]:
    """The closed loop's stability, then its margins (none for a loop that does not settle)."""
    if not m.stable:
        return [("closed loop", f"unstable (radius {m.spectral_radius:.5g}): no margins", "—")]
    lo, hi = m.stable_gain_range
    kind = "conditionally stable" if lo > 0 else "stable"
    return [
        ("closed loop", f"{kind} (radius {m.spectral_radius:.5g})", "—"),
        ("stable gain factors", f"{lo:.3g} < k < {hi:.3g}", "×"),
        ("gain margin", f"{m.gain_margin:.3g}", "×"),
        ("phase margin", f"{m.phase_margin:.3g}", "°"),
        ("disk margin", f"{m.disk_margin:.3g}", "—"),
    ]


def figure(result: OwnDataAnalysis):
    """Four panels: FRF and model, coherence, held-out simulation, ``|S|`` of the design.

    Parameters
    ----------
    result : OwnDataAnalysis

    Returns
    -------
    matplotlib.figure.Figure
        Not registered with pyplot.

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.records import Record
    >>> from cvib.book.own_data import analyse, figure
    >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 0.01)
    >>> u = np.random.default_rng(2).standard_normal(1000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> y = y + 0.05 * np.random.default_rng(3).standard_normal(1000)
    >>> len(figure(analyse(Record.from_arrays(u, y, dt=0.01))).axes)
    4
    """
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 5.6), layout="constrained")
    (ax_g, ax_c), (ax_t, ax_s) = fig.subplots(2, 2)
    frf, fit = result.frf, result.fit
    f = frf.f_hz[frf.f_hz > 0]
    ax_g.semilogy(frf.f_hz[1:], np.abs(frf.response[1:]), color="0.5", lw=1, label="H1")
    g_model = analysis.frequency_response(fit.model, f)
    ax_g.semilogy(f, np.abs(g_model), color="C0", lw=1.2, label=f"model, order {fit.order}")
    ax_g.set_ylabel("|G| (y / u)")
    ax_g.legend(fontsize=7.5)
    ax_c.plot(frf.f_hz, frf.coherence, color="C2", lw=1)
    ax_c.set_ylim(0, 1.05)
    ax_c.set_ylabel("coherence γ²")
    for ax in (ax_g, ax_c, ax_s):
        ax.set_xlabel("frequency (Hz)")
        ax.grid(True, which="both", alpha=0.3)
    valid = result.validation
    y_sim = fit.simulate(valid.u, valid.y)
    ax_t.plot(valid.t, valid.y[:, 0], color="0.5", lw=0.8, label="measured")
    ax_t.plot(
        valid.t,
        np.asarray(y_sim).reshape(len(valid), -1)[:, 0],
        color="C0",
        lw=0.8,
        label=f"simulated ({result.validation_fit:.1f} %)",
    )
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel("y, held out")
    ax_t.legend(fontsize=7.5)
    if result.budget is not None:
        ax_s.semilogy(result.f_hz, result.s_abs, color="C3", lw=1.2, label="|S|")
        ax_s.axhline(1.0, color="0.4", lw=0.8)
        ax_s.axvline(result.disturbance_hz, color="C1", ls=":", lw=1, label="disturbance")
        ax_s.legend(fontsize=7.5)
    else:
        ax_s.text(
            0.5,
            0.5,
            "no design:\nsee the message",
            ha="center",
            va="center",
            transform=ax_s.transAxes,
        )
    ax_s.set_ylabel("|S| = closed / open")
    return fig


# ------------------------------------------------------------------------------ widget
def _download_link(text: str, filename: str, mime: str) -> str:
    data = base64.b64encode(text.encode()).decode()
    return (
        f'<a download="{html.escape(filename)}" href="data:{mime};base64,{data}" '
        f'target="_blank">{html.escape(filename)}</a>'
    )


def _uploaded(value) -> tuple[str, bytes] | None:
    """(name, bytes) of the first file in a FileUpload value (ipywidgets 7 or 8)."""
    if not value:
        return None
    item = value[0] if isinstance(value, list | tuple) else next(iter(value.values()))
    name = item.get("name") or item.get("metadata", {}).get("name") or "upload.csv"
    return str(name), bytes(item["content"])


def report_html(result: OwnDataAnalysis) -> str:
    """The analysis as HTML: the summary table, notes and the download links.

    Parameters
    ----------
    result : OwnDataAnalysis

    Returns
    -------
    str

    Examples
    --------
    >>> import numpy as np, control
    >>> from cvib.records import Record
    >>> from cvib.book.own_data import analyse, report_html
    >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], [[0.0]], 0.01)
    >>> u = np.random.default_rng(2).standard_normal(1000)
    >>> y = control.forced_response(plant, U=u).outputs
    >>> y = y + 0.05 * np.random.default_rng(3).standard_normal(1000)
    >>> "controller.c" in report_html(analyse(Record.from_arrays(u, y, dt=0.01)))
    True
    """
    rows = "".join(
        f"<tr><td>{html.escape(q)}</td><td>{html.escape(v)}</td><td>{html.escape(u)}</td></tr>"
        for q, v, u in summary_table(result).itertuples(index=False)
    )
    out = f"<table>{rows}</table>"
    if result.notes:
        items = "".join(f"<li>{html.escape(n)}</li>" for n in result.notes)
        out += f"<p>Warnings on the way:</p><ul>{items}</ul>"
    if result.controller_json:
        out += (
            "<p>Download the controller: "
            + _download_link(result.controller_json, "controller.json", "application/json")
            + " · "
            + _download_link(result.controller_c, "controller.c", "text/x-c")
            + "</p>"
        )
    return out


def own_data_explorer(content: bytes | None = None, name: str = "upload.csv"):
    """A live explorer for a CSV file of your own: columns, fs, model, checks, budget, export.

    Upload a CSV file (a header line, one sample per line), pick the input, the output and
    the time column or the sample rate, the identification share and the peak command
    budget; the explorer shows :func:`figure` and :func:`summary_table` of
    :func:`analyse` and links to download the controller as JSON or C. A bad file or a
    failed step shows its message; nothing is raised into the log.

    Parameters
    ----------
    content : bytes, optional
        A CSV file to start with (as if uploaded).
    name : str, default "upload.csv"
        Its name.

    Returns
    -------
    ipywidgets.VBox

    Examples
    --------
    >>> from cvib.book.own_data import own_data_explorer
    >>> callable(own_data_explorer)
    True
    """
    import ipywidgets as widgets

    style = {"description_width": "initial"}
    upload = widgets.FileUpload(accept=".csv", multiple=False, description="CSV file")
    u_col = widgets.Dropdown(options=[], description="input u", style=style)
    y_col = widgets.Dropdown(options=[], description="output y", style=style)
    t_col = widgets.Dropdown(options=["(none: give fs)"], description="time", style=style)
    fs = widgets.BoundedFloatText(value=1.0, min=1e-6, max=1e9, description="fs (Hz)", style=style)
    frac = widgets.FloatSlider(
        value=FRACTION,
        min=FRACTION_RANGE[0],
        max=FRACTION_RANGE[1],
        step=0.05,
        description="identification share",
        continuous_update=False,
        style=style,
        layout=widgets.Layout(width=SLIDER_WIDTH),
    )
    budget = widgets.FloatLogSlider(
        value=1.0,
        base=10,
        min=-4,
        max=4,
        step=0.1,
        description="peak command budget (u)",
        continuous_update=False,
        style=style,
        layout=widgets.Layout(width=SLIDER_WIDTH),
    )
    image = widgets.Image(format="png")
    text = widgets.HTML()
    state: dict[str, Any] = {"content": content, "name": name, "busy": False}

    def message(exc: BaseException) -> None:
        text.value = (
            '<span style="color:#b00020"><b>No result:</b> '
            f"{html.escape(type(exc).__name__)}: {html.escape(str(exc))}</span>"
        )
        image.value = b""

    def update(_change=None) -> None:
        if state["busy"] or state["content"] is None or not u_col.value:
            return
        try:
            time = None if t_col.index == 0 else t_col.value
            # the loader's warnings go into the report with the analysis' own: a reader
            # in a notebook sees them next to the numbers, not in the cell's stderr
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                rec = record_from_csv(
                    state["content"],
                    u=u_col.value,
                    y=y_col.value,
                    fs=None if time else fs.value,
                    time=time,
                    name=state["name"],
                )
                result = analyse(rec, fraction=frac.value, u_peak=budget.value)
                fig = figure(result)
                buf = io.BytesIO()
                fig.savefig(buf, format="png", dpi=80)
            notes = dict.fromkeys([*(str(w.message) for w in caught), *result.notes])
            result = dataclasses.replace(result, notes=tuple(notes))
            image.value = buf.getvalue()
            text.value = report_html(result)
        except Exception as exc:  # shown to the reader, never raised into the log
            message(exc)

    def load(new: bytes, new_name: str) -> None:
        state["busy"] = True
        try:
            cols = csv_columns(new)
        except Exception as exc:
            state["content"] = None
            message(exc)
            return
        finally:
            state["busy"] = False
        state["busy"] = True
        state["content"], state["name"] = new, new_name
        u_col.options, y_col.options = cols, cols
        u_col.value, y_col.value = cols[0], cols[1]
        t_col.options = ["(none: give fs)", *cols]
        t_col.index = 0
        state["busy"] = False
        update()

    def on_upload(change) -> None:
        try:
            got = _uploaded(change["new"])
        except Exception as exc:
            message(exc)
            return
        if got is not None:
            load(got[1], got[0])

    upload.observe(on_upload, names="value")
    for w in (u_col, y_col, t_col, fs, frac, budget):
        w.observe(update, names="value")
    if content is not None:
        load(bytes(content), name)
    else:
        text.value = "Upload a CSV file: a header line with the column names, then samples."
    box = widgets.VBox(
        [
            upload,
            widgets.HBox([u_col, y_col, t_col]),
            widgets.HBox([fs, frac]),
            budget,
            image,
            text,
        ]
    )
    box._own_data = {
        "update": update,
        "load": load,
        "text": text,
        "image": image,
        "u": u_col,
        "y": y_col,
        "time": t_col,
        "fs": fs,
        "fraction": frac,
        "budget": budget,
    }
    return box
