"""Monte Carlo studies of the whole chain: identify, design, run on the true beam.

Reusable run functions, shaped for :func:`cvib.sweeps.sweep` (keyword settings plus an
``rng``, a flat dict of scalars back):

- :func:`identify_design_run`: one chain of the book's "Beyond the paper" part. A chirp
  drives the virtual rig (:meth:`cvib.sim.rig.Rig.run`), a 4th-order subspace model is
  identified from the record (:func:`cvib.n4sid`), LQG controllers are designed on that
  model (:func:`cvib.lqg.design`: plain or with a model of the paper's 35 Hz disturbance
  (:func:`disturbance_hz`), with hand-picked
  noise covariances or the identified noise model), and each controller is closed, unchanged,
  around the *true* control channel of the beam (:meth:`cvib.sim.rig.Rig.plant`).
- :func:`robustness_prediction_run`: the same chain up to the designs, then, in place of
  the true beam, each controller over a bootstrap set of models of the chain's own record
  (:func:`cvib.validation.bootstrap_models`, :func:`cvib.validation.robustness_over`):
  the robustness a user predicts from one record.
- :func:`certificate_run`: the same chain up to the designs, then Vinnicombe's ν-gap
  certificate (:mod:`cvib.certificate`) of each controller over three model sets of the
  record (the bootstrap, the asymptotic covariance, and a "wide" set with what
  identification cannot see: the control patch's channel, neighbouring orders, other
  records), beside the true control channel and the loop's outcome on it.
- :func:`accuracy_run`: the first mode's frequency and damping errors of one subspace
  identification of a known two-mode beam (:func:`two_mode_beam`), for a record length, an
  SNR, a horizon, a weighting and an estimator.

They pass every identification option explicitly (order, horizon, weighting, estimator,
``feedthrough=False``), so that a change of :func:`cvib.n4sid`'s defaults does not change a
stored study; only ``horizon=None`` asks for the default, to test it.

Examples
--------
>>> from cvib.book import studies
>>> row = studies.accuracy_run(n_samples=20_000, snr_db=20.0, horizon=20, rng=0)
>>> abs(row["f1_err_pct"]) < 0.1, abs(row["zeta1_err_pct"]) < 10
(True, True)
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Iterable
from typing import Any, NamedTuple

import control
import numpy as np
import pandas as pd
import scipy.signal

from .. import certificate, loop, lqg, signals, validation
from .._validate import check_choice, check_integer, check_positive, check_real, check_rng
from ..analysis import frequency_response
from ..budgets import BudgetDesign, design_for_budget
from ..sim import rig
from ..sim.beam import CantileverBeam
from ..subspace import n4sid, suggest_horizon
from . import paper
from .protocol import nearest_mode

__all__ = [
    "CERTIFICATE_SETS",
    "DESIGNS",
    "HAND_Q",
    "HAND_W",
    "HIL",
    "IDENTIFY_CHANNELS",
    "IMPLEMENTATION",
    "IMPLEMENTED_MEASURED_S",
    "IMPLEMENTED_RUN_S",
    "NOISE_MODELS",
    "ROBUST_FALLBACKS",
    "TWO_MODE_ZETA",
    "VARIANTS",
    "HILResult",
    "LoopPoles",
    "accuracy_run",
    "blas_kernels",
    "certificate_run",
    "disturbance_hz",
    "hardware_in_the_loop",
    "identify_design_run",
    "implemented_chain_run",
    "implemented_rig",
    "lock_in_amplitude",
    "long_form",
    "loop_poles",
    "oscillatory_part",
    "recovery_time",
    "rig_accuracy_run",
    "robust_design",
    "robust_model",
    "robustness_prediction_run",
    "sliding_amplitude",
    "summarize",
    "true_first_mode",
    "two_mode_beam",
    "two_mode_hz",
    "two_mode_record",
]

#: Controller structures: plain LQG, and LQG with an undamped model of the disturbance at
#: :func:`disturbance_hz`.
DESIGNS = ("lqg", "dm")
#: Where the Kalman filter's noise covariances come from: hand-picked ``W = w BBᵀ, V = 1``
#: (:func:`cvib.lqg.output_weighting`), the identified noise model (``noise=fit``), or
#: ``"robust"``: the core's own procedure, :func:`cvib.design_for_budget` with its
#: defaults on a stable identification (:func:`robust_model`, :func:`robust_design`).
NOISE_MODELS = ("hand", "fit", "robust")
#: The controllers of one chain, ``"<design>-<noise>"``: the four of chapter 7's first
#: study, then ``"dm-robust"``, the core's procedure (:func:`robust_design`).
VARIANTS = (*tuple(f"{d}-{n}" for d in DESIGNS for n in NOISE_MODELS[:2]), "dm-robust")
#: Which patch the identification chirp drives (:func:`identify_design_run`): the exciter
#: (the paper's experiment: the model is of the exciter → sensor channel, while the
#: controller actuates the control patch) or the control patch itself (the model is of the
#: channel the loop closes, ``Rig.plant()[0, 1]``).
IDENTIFY_CHANNELS = ("exciter", "control")
#: Orders tried, in turn, when the chain's 4th-order identification fails or is unstable
#: (the robust procedure): the order of the largest singular-value gap of the rig's
#: records (2: the first mode), then 4 with ``stable=True``.
ROBUST_FALLBACKS = ({"order": 2}, {"order": 4, "stable": True})
#: Hand-picked weights ``q`` and ``w`` of :func:`cvib.lqg.output_weighting` (``Q = q CᵀC``,
#: ``R = 1``, ``W = w BBᵀ``, ``V = 1``): the design chapter 4 runs on the true beam.
HAND_Q = 0.1
#: Hand-picked process-noise weight ``w`` (``W = w BBᵀ``, ``V = 1``), the partner of
#: :data:`HAND_Q`.
HAND_W = 0.1
#: Damping ratio of both modes of the accuracy study's two-mode beam. ASSUMPTION: 1 %, a
#: typical value for a clamped steel strip.
TWO_MODE_ZETA = 0.01


def disturbance_hz() -> float:
    """Frequency of the disturbance the chain scores, and of its disturbance model, Hz.

    The paper's first disturbance (§4, Fig. 15), read from :func:`cvib.book.paper.claims`
    (``disturbance_35hz_frequency``).

    Returns
    -------
    float
        Frequency in Hz, a little above the first mode's.

    Examples
    --------
    >>> disturbance_hz(), disturbance_hz() > two_mode_hz()[0]
    (35.0, True)
    """
    return float(paper.claims()["disturbance_35hz_frequency"])


def two_mode_hz() -> tuple[float, float]:
    """Natural frequencies of the accuracy study's two-mode beam (:func:`two_mode_beam`), Hz.

    The paper's two measured natural frequencies (§2, Fig. 5), read from
    :func:`cvib.book.paper.claims`. ASSUMPTION: the test beam has these two modes only,
    with the damping ratio :data:`TWO_MODE_ZETA` for both.

    Returns
    -------
    (float, float)
        ``f₁`` and ``f₂`` in Hz.

    Examples
    --------
    >>> two_mode_hz()
    (32.8, 195.0)
    """
    c = paper.claims()
    return float(c["first_natural_frequency"]), float(c["second_natural_frequency"])


def true_first_mode(beam: CantileverBeam | None = None) -> tuple[float, float]:
    """First natural frequency (Hz) and damping ratio of the virtual rig's beam.

    Parameters
    ----------
    beam : CantileverBeam, optional
        Default ``CantileverBeam()``, the rig's beam.

    Returns
    -------
    (float, float)
        ``f₁`` in Hz and ``ζ₁`` (dimensionless).

    Examples
    --------
    >>> f1, zeta1 = true_first_mode()
    >>> round(f1, 1), zeta1
    (32.8, 0.013)
    """
    beam = CantileverBeam() if beam is None else beam
    return float(beam.natural_frequencies(1)[0]), float(beam.damping_ratios[0])


def _first_mode(fit, dt: float, truth: tuple[float, float]) -> dict[str, float]:
    """The identified pair nearest the true first mode: f₁ (Hz), ζ₁ and their errors (%)."""
    f_true, zeta_true = truth
    f_id, z_id = nearest_mode(fit.poles, dt, f_true)
    return {
        "f1_hz": f_id,
        "zeta1": z_id,
        "f1_err_pct": 100.0 * (f_id / f_true - 1.0),
        "zeta1_err_pct": 100.0 * (z_id / zeta_true - 1.0),
    }


def oscillatory_part(fit):
    """The identified model and its noise model restricted to its complex pole pairs.

    In the real modal basis of ``A`` (each complex pair a 2 × 2 block, each real pole a
    1 × 1 block), the states of the real poles are dropped from ``A``, ``B``, ``C``, the
    Kalman gain ``K`` and the noise covariances ``Q``, ``S`` (``R`` is kept). The result
    depends on the input-output model only, not on its state basis. Real poles of a model
    identified from detrended data sit near ``z = 1`` (drift, no resonance) or near the
    Nyquist frequency, where the identification has no information.

    Parameters
    ----------
    fit : IdentifiedModel
        From :func:`cvib.n4sid`.

    Returns
    -------
    IdentifiedModel
        Same fields, with the reduced ``model``, ``order``, ``K``, ``Q``, ``S``.

    Raises
    ------
    ValueError
        If the model has no complex pole pair.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> sys = control.ss(np.diag([0.5, 0.9]), [[1.0], [1.0]], [[1.0, 1.0]], 0, 0.01)
    >>> sys = control.append(sys, control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1], [0]],
    ...                                      [[1, 0]], 0, 0.01))
    >>> sys = control.ss(sys.A, sys.B @ [[1.0], [1.0]], sys.C.sum(0, keepdims=True), 0, 0.01)
    >>> u = np.random.default_rng(0).standard_normal(3000)
    >>> y = control.forced_response(sys, U=u).outputs
    >>> fit = cvib.n4sid(u, y, 4, dt=0.01, horizon=10, feedthrough=False)
    >>> oscillatory_part(fit).order
    2
    """
    A, B, C = (np.asarray(x, dtype=float) for x in (fit.model.A, fit.model.B, fit.model.C))
    lam, vec = np.linalg.eig(A)
    cols, keep = [], []
    for i in np.argsort(-lam.imag, kind="stable"):
        if lam[i].imag > 1e-9 * max(1.0, abs(lam[i])):
            keep += [len(cols), len(cols) + 1]
            cols += [vec[:, i].real, vec[:, i].imag]
        elif abs(lam[i].imag) <= 1e-9 * max(1.0, abs(lam[i])):
            cols.append(vec[:, i].real)
    if not keep:
        raise ValueError("fit has no complex pole pair: no oscillatory part")
    T = np.column_stack(cols)
    Ti = np.linalg.inv(T)
    k = np.array(keep)
    model = control.ss(
        (Ti @ A @ T)[np.ix_(k, k)], (Ti @ B)[k], (C @ T)[:, k], fit.model.D, fit.model.dt
    )
    return dataclasses.replace(
        fit,
        model=model,
        order=len(k),
        L=(Ti @ fit.L)[k],
        QN=(Ti @ fit.QN @ Ti.T)[np.ix_(k, k)],
        NN=(Ti @ fit.NN)[k],
    )


def robust_model(u, y, fit, **options):
    """The model the robust procedure (``"dm-robust"``) designs on: a stable identification.

    The chain's 4th-order identification ``fit`` if it succeeded with a stable ``A``; else
    :func:`cvib.n4sid` again with each of :data:`ROBUST_FALLBACKS` in turn (same
    ``options``), the first stable one. The controller is then made by the core alone
    (:func:`robust_design`).

    Parameters
    ----------
    u, y : numpy.ndarray
        The identification record.
    fit : IdentifiedModel or None
        The chain's 4th-order identification (None: it failed).
    **options
        Keyword arguments of :func:`cvib.n4sid` other than the order.

    Returns
    -------
    IdentifiedModel

    Raises
    ------
    ValueError
        If no identification is stable.

    Examples
    --------
    >>> import numpy as np, control, cvib
    >>> sys = control.ss([[0.9, 0.3], [-0.3, 0.9]], [[1.0], [0.0]], [[1.0, 0.0]], 0, 0.01)
    >>> u = np.random.default_rng(0).standard_normal(2000)
    >>> y = control.forced_response(sys, U=u).outputs
    >>> robust_model(u, y, None, dt=0.01, horizon=10, feedthrough=False).order
    2
    """
    return _robust_fit(u, y, fit, **options)


def robust_design(
    fit, *, washout_hz: float | str | None = None, disturbance_model: bool | None = True
) -> BudgetDesign:
    """The controller of the robust procedure (``"dm-robust"``): one call of the core.

    :func:`cvib.design_for_budget` with its defaults (one sample of computation delay in
    the design, a stable controller) on the stable identification ``fit``
    (:func:`robust_model`), for the paper's disturbance (:func:`disturbance_hz`, its
    open-loop amplitude ``disturbance_35hz_open_loop_amplitude`` of
    :func:`cvib.book.paper.claims`) with a disturbance model at that frequency, the
    weights on the paper's first mode only (``modes=[first_natural_frequency]``), the
    rig's amplifier budget (``u_peak = VOLTAGE_LIMIT_V / AMPLIFIER_GAIN`` of
    :mod:`cvib.sim.rig`, V before the amplifier) and the identified innovation variance
    (``fit.RN``) as the sensor noise. Nothing in it is tuned to the chain's outcome.
    The ideal chain reads a zeroed (detrended) sensor, so it needs no washout
    (``washout_hz=None``); the implemented chain (:func:`implemented_chain_run`) reads the
    raw sensor and uses the core's default washout (``"auto"``).

    Parameters
    ----------
    fit : IdentifiedModel
        A stable identification of the exciter channel (:func:`robust_model`).
    washout_hz : float, "auto" or None, default None
        :func:`cvib.design_for_budget`'s washout on the reading.
    disturbance_model : bool or None, default True
        Its disturbance model (None, the core's default: tried, and dropped with a
        warning when no ρ then meets the constraints).

    Returns
    -------
    cvib.budgets.BudgetDesign

    Examples
    --------
    >>> row = identify_design_run(200.0, 20.0, 1.0, rng=0, variants=("dm-robust",))
    >>> row["dm-robust:unstable"], bool(row["dm-robust:s35"] < 1e-6)
    (False, True)
    """
    claims = paper.claims()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "no constraint binds": reported
        return design_for_budget(
            fit,
            u_peak=rig.VOLTAGE_LIMIT_V / rig.AMPLIFIER_GAIN,
            disturbance_hz=disturbance_hz(),
            disturbance_amplitude=float(claims["disturbance_35hz_open_loop_amplitude"]),
            noise_variance=float(np.asarray(fit.RN).item()),
            modes=[float(claims["first_natural_frequency"])],
            disturbance_model=disturbance_model,
            washout_hz=washout_hz,
        )


def _robust_fit(u, y, fit, **options):
    """The stable identification :func:`robust_model` reduces (``fit`` or a fallback)."""
    if fit is None or np.max(np.abs(fit.poles)) >= 1.0:
        fit = None
        for extra in ROBUST_FALLBACKS:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", UserWarning)
                    cand = n4sid(u, y, **{**options, **extra})
            except (ValueError, np.linalg.LinAlgError):
                continue
            if np.max(np.abs(cand.poles)) < 1.0:
                fit = cand
                break
        if fit is None:
            raise ValueError("no stable identification: the robust procedure has no model")
    return fit


def _design(fit, variant: str, q: float, w: float):
    """One of :data:`VARIANTS` on the identified model ``fit``."""
    structure, noise = variant.split("-")
    model = fit.model
    Q, R, W, V = lqg.output_weighting(model, q, w)
    extra: dict[str, Any] = {"estimator": "current"}
    if structure == "dm":
        extra["disturbance_hz"] = (disturbance_hz(),)
    if noise == "robust":  # the core's procedure on robust_model's identification
        return robust_design(fit).design
    if noise == "fit":
        return lqg.design(model, Q, R, noise=fit, **extra)
    return lqg.design(model, Q, R, W, V, **extra)


def _model_disk_margin(dsg) -> float:
    """Balanced disk margin ``1 / max |S - 1/2|`` of ``dsg`` on its own model (801 points).

    A figure the designer has from the data alone, before the loop meets the beam; 0 if
    the loop is unstable on the model.
    """
    if np.max(np.abs(dsg.closed_loop_poles)) >= 1.0:
        return 0.0
    f = np.linspace(0.0, 0.5 / dsg.dt, 801)
    return float(1.0 / np.max(np.abs(loop.sensitivity(dsg, f) - 0.5)))


def _true_loop(dsg, true_ctrl, f_ref: float) -> dict[str, float]:
    """Spectral radius, |S| at ``f_ref`` (Hz) and band edge of ``dsg`` on the true beam,
    and the radius with one sample of computation delay more than the design's."""
    closed = control.feedback(dsg.loop_plant(true_ctrl), dsg.controller)
    rho = float(np.max(np.abs(np.linalg.eigvals(closed.A))))
    late = control.feedback(
        dsg.loop_plant(loop.implemented_plant(true_ctrl, delay_samples=1)), dsg.controller
    )
    rho_late = float(np.max(np.abs(np.linalg.eigvals(late.A))))
    out = {"rho": rho, "unstable": bool(rho >= 1.0), "rho_late": rho_late}
    if rho >= 1.0:  # no steady state: suppression and band are undefined
        return out | {"s35": math.nan, "edge_hz": math.nan}
    s35 = float(abs(loop.sensitivity(dsg, [f_ref], plant=true_ctrl)[0]))
    edge = math.nan
    if s35 < 1.0:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            edge = float(loop.band_edge(dsg, plant=true_ctrl, f_ref_hz=f_ref, n_points=401))
    return out | {"s35": s35, "edge_hz": edge}


def identify_design_run(
    fs: float,
    duration: float,
    noise_std_um: float,
    *,
    rng: np.random.Generator | int | None,
    variants: Iterable[str] = VARIANTS,
    order: int = 4,
    horizon: int | None = None,
    weighting: str = "moesp",
    estimator: str = "output-error",
    chirp_hz: tuple[float, float] = (0.0, 100.0),
    rms: float = 1.0,
    q: float = HAND_Q,
    w: float = HAND_W,
    identify_channel: str = "exciter",
) -> dict[str, Any]:
    """One chain: identify on the virtual rig, design on the model, run on the true beam.

    1. A linear chirp ``chirp_hz`` (RMS ``rms`` V before the ×30 amplifier) of ``duration``
       s at ``fs`` drives the exciter of the virtual rig (:meth:`cvib.sim.rig.Rig.run`,
       sensor noise ``noise_std_um`` per internal sample, every other setting the rig's),
       or, with ``identify_channel="control"``, the control patch (the exciter at rest).
    2. :func:`cvib.n4sid` identifies an ``order``-state model with the options given (all
       explicit, ``D = 0``; ``horizon`` None means :func:`cvib.subspace.suggest_horizon`
       for the true first mode, 2.5 of its periods).
    3. For each of ``variants`` a controller is designed on the model
       (:func:`cvib.lqg.design`, ``Q = q CᵀC``, ``R = 1``, the current estimator):
       ``"lqg-hand"`` with ``W = w BBᵀ``, ``V = 1``; ``"lqg-fit"`` with the identified noise
       model (``noise=fit``); ``"dm-…"`` the same with a disturbance model at
       :func:`disturbance_hz` (``disturbance_hz=(35.0,)``); ``"dm-robust"`` the core's
       procedure, :func:`robust_design` (:func:`cvib.design_for_budget` with its
       defaults: one sample of computation delay, a stable controller) on
       :func:`robust_model` (its own fallback identification when the chain's fails or
       is unstable).
    4. Each controller is closed around the true control channel (control patch → beam
       with 3 modes → averaged sensor, sampled at ``fs``: :meth:`cvib.sim.rig.Rig.plant`).
       With the disturbance entering anywhere upstream of the sensor, its steady
       suppression ratio is ``|S(35 Hz)|`` of that loop.

    Parameters
    ----------
    fs : float
        Sample rate of identification and control, Hz.
    duration : float
        Identification record length, s.
    noise_std_um : float
        Sensor noise std per internal sample, µm (the rig's default 1.0; the DAQ sees it
        divided by √265 after the moving average).
    rng : numpy.random.Generator or int
        Source of the sensor noise (the chirp is deterministic).
    variants : iterable of str, default :data:`VARIANTS`
        Which controllers to design.
    order, horizon, weighting, estimator
        Options of :func:`cvib.n4sid` (defaults: 4, 2.5 periods of f₁, ``"moesp"``,
        ``"output-error"``).
    chirp_hz : (float, float), default (0, 100)
        Chirp band, Hz (the upper end is clipped to the Nyquist frequency).
    rms : float, default 1.0
        Chirp RMS in V before the amplifier.
    q, w : float, default :data:`HAND_Q`, :data:`HAND_W`
        Weights of :func:`cvib.lqg.output_weighting`.
    identify_channel : {"exciter", "control"}, default "exciter"
        The patch the chirp drives (:data:`IDENTIFY_CHANNELS`). ``"exciter"`` is the
        paper's experiment: the model is of the exciter → sensor channel, a different
        channel from the one the controller actuates (``Rig.plant()[0, 1]``, the control
        patch → sensor). ``"control"`` identifies that channel itself, with the same sensor
        noise (same ``rng``): the difference between the two is the share of the
        exciter/control mismatch in a result.

    Returns
    -------
    dict
        ``identified`` (False if :func:`cvib.n4sid` failed: then every model number is NaN,
        every loop counts as unstable and its ``error`` says why; ``"dm-robust"`` has its
        own fallback identification, and its ``error`` starts with ``"no model"`` only when
        that fails too), ``f1_hz``, ``zeta1`` (the
        identified pair nearest the true f₁), ``f1_err_pct``,
        ``zeta1_err_pct`` (relative to the true beam, %), ``horizon`` (the horizon used,
        only when `horizon` is None: a given one is the caller's own setting), and for each
        variant ``v``: ``v:rho`` (spectral radius of the true loop, through the delay the
        controller was designed for), ``v:rho_moved`` (the largest modulus of the
        closed-loop poles the controller moved, :func:`loop_poles`: at 200 Hz ``v:rho`` is
        often the beam's second mode, 205 Hz aliased to 5.5 Hz, which no controller here
        moves), ``v:unstable``, ``v:rho_late`` (the radius with one sample of computation
        delay more),
        ``v:s35`` (``|S|`` at 35 Hz, NaN if unstable), ``v:edge_hz`` (upper edge of the
        band around 35 Hz where ``|S| < 1``, on a grid of 401 frequencies refined by root
        finding; NaN if unstable or no band), ``v:s35_model`` (``|S|`` at 35 Hz on the model the
        controller was designed for), ``v:alpha_model`` (the balanced disk margin
        ``1 / max |S − 1/2|`` on that model, 801 frequencies: a figure known before the
        loop meets the beam) and ``v:error`` (empty, or why the design failed; the
        loop then counts as unstable).

    Examples
    --------
    >>> row = identify_design_run(200.0, 20.0, 1.0, rng=0, variants=("lqg-hand",))
    >>> round(row["f1_hz"], 1), row["lqg-hand:unstable"], round(row["lqg-hand:s35"], 1)
    (32.8, False, 0.3)
    """
    fs = check_positive("fs", fs)
    duration = check_positive("duration", duration)
    noise_std_um = check_positive("noise_std_um", noise_std_um, strict=False)
    order = check_integer("order", order, minimum=1)
    variants = tuple(check_choice("variants", v, VARIANTS) for v in variants)
    f_true, zeta_true = true_first_mode()
    f_dist = disturbance_hz()
    dt = 1.0 / fs
    identify_channel = check_choice("identify_channel", identify_channel, IDENTIFY_CHANNELS)
    rec, true_ctrl, options, fit, why, chosen = _chain(
        fs,
        duration,
        noise_std_um,
        rng,
        order,
        horizon,
        weighting,
        estimator,
        chirp_hz,
        rms,
        identify_channel,
    )
    horizon = options["horizon"]
    nan = math.nan
    if fit is None:
        row = {"identified": False, "f1_hz": nan, "zeta1": nan, "f1_err_pct": nan}
        row |= {"zeta1_err_pct": nan} | ({"horizon": int(horizon)} if chosen else {})
    else:
        row = {"identified": True, **_first_mode(fit, dt, (f_true, zeta_true))}
        if chosen:
            row["horizon"] = int(fit.horizon)
    for v in variants:
        try:
            if v == "dm-robust":
                try:  # its own identification: no model only when that fails too
                    model = robust_model(rec.u, rec.y, fit, **options)
                except (ValueError, np.linalg.LinAlgError) as exc:
                    raise _NoModel(f"no model: {type(exc).__name__}: {exc}"[:160]) from exc
                dsg = _design(model, v, q, w)
            elif fit is None:
                raise _NoModel(why)
            else:
                dsg = _design(fit, v, q, w)
        except (_NoModel, ValueError, np.linalg.LinAlgError) as exc:
            res = {"rho": nan, "unstable": True, "rho_late": nan, "s35": nan, "edge_hz": nan}
            res["rho_moved"] = nan
            res["s35_model"] = nan
            res["alpha_model"] = nan
            res["error"] = (
                str(exc) if isinstance(exc, _NoModel) else (f"{type(exc).__name__}: {exc}"[:160])
            )
        else:
            res = _true_loop(dsg, true_ctrl, f_dist)
            res["rho_moved"] = loop_poles(dsg, true_ctrl).rho_moved
            s35_model = abs(loop.sensitivity(dsg, [f_dist])[0])
            res |= {
                "s35_model": float(s35_model),
                "alpha_model": _model_disk_margin(dsg),
                "error": "",
            }
        row |= {f"{v}:{k}": val for k, val in res.items()}
    return row


#: The implementation of the implemented chain study (:func:`implemented_chain_run`): one
#: sample of computation delay (the design's), a 2nd-order analog Butterworth anti-alias
#: filter at 0.4 of the sample rate, the amplifier's ±200 V, a 16-bit ADC and DAC, and the
#: raw reading (stand-off and drift).
IMPLEMENTATION = {
    "delay_samples": 1,
    "anti_alias": "analog Butterworth, order 2, cutoff 0.4 fs",
    "anti_alias_order": 2,
    "anti_alias_fraction": 0.4,
    "voltage_limit_v": rig.VOLTAGE_LIMIT_V,
    "adc_bits": 16,
    "reading": "raw (offset_um and drift_um_per_s of cvib.sim.rig)",
}
#: Length (s) of each implemented chain's closed-loop run, and of its measured end.
IMPLEMENTED_RUN_S = 6.0
IMPLEMENTED_MEASURED_S = 3.0


def implemented_rig(fs: float, noise_std_um: float) -> rig.Rig:
    """The rig of :data:`IMPLEMENTATION` at ``fs`` with the sensor noise given.

    Parameters
    ----------
    fs : float
        Sample rate, Hz.
    noise_std_um : float
        Sensor noise per internal sample, µm.

    Returns
    -------
    cvib.sim.rig.Rig

    Examples
    --------
    >>> bench = implemented_rig(200.0, 1.0)
    >>> bench.anti_alias_hz, bench.adc_bits, bench.voltage_limit_v
    (80.0, 16, 200.0)
    """
    return rig.Rig(
        fs,
        noise_std_um=noise_std_um,
        anti_alias_hz=IMPLEMENTATION["anti_alias_fraction"] * fs,
        anti_alias_order=IMPLEMENTATION["anti_alias_order"],
        adc_bits=IMPLEMENTATION["adc_bits"],
        voltage_limit_v=IMPLEMENTATION["voltage_limit_v"],
    )


def lock_in_amplitude(y: np.ndarray, t: np.ndarray, f_hz: float) -> float:
    """Amplitude of the ``f_hz`` component of ``y`` (least squares on a sine, a cosine
    and a constant).

    Parameters
    ----------
    y : array_like
        The signal.
    t : array_like
        Its sample times, s.
    f_hz : float
        The frequency, Hz.

    Returns
    -------
    float
        The amplitude, in the unit of ``y``.

    Examples
    --------
    >>> t = np.arange(1000) / 200.0
    >>> round(lock_in_amplitude(3.0 * np.sin(2 * np.pi * 35.0 * t + 1.0) + 5.0, t, 35.0), 9)
    3.0
    """
    wt = 2 * np.pi * f_hz * np.asarray(t)
    X = np.column_stack([np.sin(wt), np.cos(wt), np.ones_like(wt)])
    coef, *_ = np.linalg.lstsq(X, np.asarray(y, dtype=float), rcond=None)
    return float(np.hypot(coef[0], coef[1]))


def implemented_chain_run(
    fs: float,
    duration: float,
    noise_std_um: float,
    *,
    rng: np.random.Generator | int | None,
    order: int = 4,
    identify_channel: str = "exciter",
) -> dict[str, Any]:
    """One chain of :func:`identify_design_run` with the implementation in the loop.

    The record is made on :func:`implemented_rig` (the anti-alias filter and the ADC in
    it), the controller by the core alone, :func:`robust_design` with the core's defaults
    (``cvib.design_for_budget``: one sample of computation delay, a stable controller, the
    washout for the raw reading, the disturbance model tried), on :func:`robust_model`'s
    stable
    identification. The loop is then analysed on the true control channel with the
    filter (``v:rho``, ``v:unstable``, ``v:s35``, ... as in :func:`identify_design_run`,
    ``v = "dm-robust"``) and run, for :data:`IMPLEMENTED_RUN_S` s, on the rig as a target
    runs the export (:meth:`cvib.sim.rig.Rig.run_closed_loop`: raw reading, ADC, DAC,
    ±200 V with anti-windup, the delay) against the paper's 35 Hz disturbance at its
    open-loop amplitude through the exciter: ``v:s35_run`` is the residual 35 Hz amplitude
    over the last :data:`IMPLEMENTED_MEASURED_S` s (the disturbance's and the sensor
    noise's fed back: at the chain study's 300 µm per internal sample it is mostly the
    noise's) over the open-loop amplitude (NaN if the loop is unstable),
    ``v:clipped_pct`` the share of clipped samples.

    Parameters
    ----------
    fs : float
        Sample rate of identification and control, Hz.
    duration : float
        Identification record length, s.
    noise_std_um : float
        Sensor noise per internal sample, µm.
    rng : numpy.random.Generator or int
        Source of the sensor noise.
    order : int, default 4
        Order of the chain's identification.
    identify_channel : {"exciter", "control"}, default "exciter"
        The patch the chirp drives (as :func:`identify_design_run`).

    Returns
    -------
    dict
        The columns of :func:`identify_design_run` for ``"dm-robust"``, and
        ``dm-robust:s35_run``, ``dm-robust:clipped_pct``, ``dm-robust:washout_hz``.

    Examples
    --------
    >>> row = implemented_chain_run(200.0, 20.0, 1.0, rng=0)
    >>> row["dm-robust:unstable"], bool(row["dm-robust:s35_run"] < 0.05)
    (False, True)
    """
    fs = check_positive("fs", fs)
    f_true, zeta_true = true_first_mode()
    f_dist = disturbance_hz()
    bench = implemented_rig(fs, noise_std_um)
    rec, true_ctrl, options, fit, _, _ = _chain(
        fs, duration, noise_std_um, rng, order, None, "moesp", "output-error",
        (0.0, 100.0), 1.0, identify_channel, bench=bench,
    )  # fmt: skip
    nan = math.nan
    row: dict[str, Any] = {"identified": fit is not None}
    if fit is None:
        row |= {"f1_hz": nan, "zeta1": nan, "f1_err_pct": nan, "zeta1_err_pct": nan}
    else:
        row |= _first_mode(fit, 1.0 / fs, (f_true, zeta_true))
    v = "dm-robust"
    try:
        try:
            model = robust_model(rec.u, rec.y, fit, **options)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise _NoModel(f"no model: {type(exc).__name__}: {exc}"[:160]) from exc
        dsg = robust_design(model, washout_hz="auto", disturbance_model=None).design
    except (_NoModel, ValueError, np.linalg.LinAlgError) as exc:
        res = {"rho": nan, "unstable": True, "rho_late": nan, "s35": nan, "edge_hz": nan}
        res |= {"rho_moved": nan, "s35_model": nan, "alpha_model": nan}
        res |= {"s35_run": nan, "clipped_pct": nan, "washout_hz": nan}
        res["error"] = (
            str(exc) if isinstance(exc, _NoModel) else f"{type(exc).__name__}: {exc}"[:160]
        )
    else:
        res = _true_loop(dsg, true_ctrl, f_dist)
        res["rho_moved"] = loop_poles(dsg, true_ctrl).rho_moved
        res["s35_model"] = float(abs(loop.sensitivity(dsg, [f_dist])[0]))
        res["alpha_model"] = _model_disk_margin(dsg)
        res["washout_hz"] = float(dsg.washout_hz)
        amplitude = float(paper.claims()["disturbance_35hz_open_loop_amplitude"])
        t = np.arange(round(IMPLEMENTED_RUN_S * fs)) / fs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            g_exc = abs(complex(frequency_response(bench.plant()[0, 0], f_dist)))
            run = bench.run_closed_loop(
                dsg, amplitude / g_exc * np.sin(2 * np.pi * f_dist * t), rng=rng
            )
        last = slice(-round(IMPLEMENTED_MEASURED_S * fs), None)
        res["clipped_pct"] = 100.0 * float(run.saturated.mean())
        res["s35_run"] = (
            nan
            if res["unstable"]
            else lock_in_amplitude(run.y_true[last], run.t[last], f_dist) / amplitude
        )
        res["error"] = ""
    row |= {f"{v}:{k}": val for k, val in res.items()}
    return row


def robustness_prediction_run(
    fs: float,
    duration: float,
    noise_std_um: float,
    *,
    rng: np.random.Generator | int | None,
    n_models: int = 20,
    variants: Iterable[str] = VARIANTS,
    order: int = 4,
    horizon: int | None = None,
    weighting: str = "moesp",
    estimator: str = "output-error",
    chirp_hz: tuple[float, float] = (0.0, 100.0),
    rms: float = 1.0,
    q: float = HAND_Q,
    w: float = HAND_W,
) -> dict[str, Any]:
    """One chain's robustness figures predicted from its record alone, before the true beam.

    Steps 1–3 of :func:`identify_design_run` with the same arguments and the same ``rng``
    (so, in a sweep with the chain study's seeds and ``seed_keys=("fs", "duration",
    "noise_std_um")``, the same record, model and controllers as its chain), then, in
    place of the true beam, a model set: :func:`cvib.validation.bootstrap_models` of the
    identification the controller was designed from (``n_models`` bootstrap records,
    the chain's identification options, stable members only; its resampling continues
    ``rng`` after the record), and each controller over it
    (:func:`cvib.validation.robustness_over`, 801 frequencies). ``"dm-robust"``'s set is
    that of its own identification (:func:`robust_model`: the chain's when stable, else
    its stable fallback), the model it designs on.

    Parameters
    ----------
    fs, duration, noise_std_um, rng, variants, order, horizon, weighting, estimator,
    chirp_hz, rms, q, w
        As :func:`identify_design_run`.
    n_models : int, default 20
        Bootstrap records per identification.

    Returns
    -------
    dict
        ``identified`` and, for each variant ``v``: ``v:alpha_nominal`` (the disk margin on
        the design's own model, :func:`identify_design_run`'s ``alpha_model``),
        ``v:alpha_min`` and ``v:alpha_median`` (least and median disk margin over the set,
        0 for a destabilised member), ``v:unstable_frac`` (fraction of the set the
        controller destabilises), ``v:n_models`` (members of the set) and ``v:error``
        (empty, or why there is no prediction: no model, no design, an unstable
        identification that a residual bootstrap cannot simulate, an empty set; every
        figure is then NaN).

    Examples
    --------
    >>> row = robustness_prediction_run(200.0, 20.0, 300.0, rng=0, n_models=4,
    ...                                 variants=("lqg-hand",))
    >>> 1 <= row["lqg-hand:n_models"] <= 4  # the stable members of 4 bootstrap records
    True
    >>> row["lqg-hand:unstable_frac"]
    0.0
    >>> bool(row["lqg-hand:alpha_min"] <= row["lqg-hand:alpha_median"])
    True
    """
    fs = check_positive("fs", fs)
    duration = check_positive("duration", duration)
    noise_std_um = check_positive("noise_std_um", noise_std_um, strict=False)
    order = check_integer("order", order, minimum=1)
    n_models = check_integer("n_models", n_models, minimum=1)
    variants = tuple(check_choice("variants", v, VARIANTS) for v in variants)
    gen = check_rng("rng", rng, allow_none=True)
    rec, _, options, fit, why, _ = _chain(
        fs, duration, noise_std_um, gen, order, horizon, weighting, estimator, chirp_hz, rms
    )
    sets: dict[int, Any] = {}

    def model_set(base):
        if id(base) not in sets:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                extra = {"stable": options["stable"]}
                sets[id(base)] = (
                    base,
                    validation.bootstrap_models(
                        base, rec.u, rec.y, n_models=n_models, rng=gen, **extra
                    ),
                )
        return sets[id(base)][1]

    nan = math.nan
    row: dict[str, Any] = {"identified": fit is not None}
    for v in variants:
        res = {k: nan for k in ("alpha_nominal", "alpha_min", "alpha_median", "unstable_frac")}
        res |= {"n_models": 0, "error": ""}
        try:
            if v == "dm-robust":
                base = _robust_fit(rec.u, rec.y, fit, **options)
                dsg = _design(base, v, q, w)
            elif fit is None:
                raise _NoModel(why)
            else:
                base = fit
                dsg = _design(fit, v, q, w)
            if np.max(np.abs(base.poles)) >= 1.0:
                raise _NoModel("unstable identification: no residual bootstrap")
            rob = validation.robustness_over(dsg, model_set(base))
        except (_NoModel, ValueError, np.linalg.LinAlgError) as exc:
            res["error"] = (
                str(exc) if isinstance(exc, _NoModel) else (f"{type(exc).__name__}: {exc}"[:160])
            )
        else:
            res["n_models"] = rob.n_models
            if rob.n_models == 0:
                res["error"] = "empty model set"
            else:
                res |= {
                    "alpha_nominal": rob.nominal_disk_margin,
                    "alpha_min": rob.worst_disk_margin,
                    "alpha_median": rob.disk_margin_quantile(0.5),
                    "unstable_frac": rob.unstable_fraction,
                }
        row |= {f"{v}:{k}": val for k, val in res.items()}
    return row


#: The model sets of :func:`certificate_run`: the residual bootstrap, the asymptotic
#: (prediction-error) covariance, and the "wide" set of what identification cannot see.
CERTIFICATE_SETS = ("boot", "asym", "wide")


def _stable_models(models) -> list:
    """The members with a stable ``A`` (a beam is a stable structure)."""
    return [m for m in models if m is not None and np.max(np.abs(m.poles)) < 1.0]


def _try_fit(u, y, order, options):
    """:func:`cvib.n4sid` or None if it fails."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            return n4sid(u, y, order, **options)
    except (ValueError, np.linalg.LinAlgError):
        return None


def _wide_set(base, chain, other_records, options) -> dict[str, Any]:
    """Models identification of the exciter record cannot give: by name (None: failed)."""
    u_c, y_c, recs = other_records
    out = {"ctrl": _try_fit(u_c, y_c, base.order, options)}
    for d in (-2, 2):
        out[f"order{d:+d}"] = (
            _try_fit(chain.rec.u, chain.rec.y, base.order + d, options)
            if base.order + d >= 1
            else None
        )
    for k, (u_k, y_k) in enumerate(recs):
        out[f"record{k + 1}"] = _try_fit(u_k, y_k, base.order, options)
    return out


def certificate_run(
    fs: float,
    duration: float,
    noise_std_um: float,
    *,
    rng: np.random.Generator | int | None,
    n_models: int = 20,
    n_records: int = 2,
    variants: Iterable[str] = VARIANTS,
    order: int = 4,
    horizon: int | None = None,
    weighting: str = "moesp",
    estimator: str = "output-error",
    chirp_hz: tuple[float, float] = (0.0, 100.0),
    rms: float = 1.0,
    q: float = HAND_Q,
    w: float = HAND_W,
) -> dict[str, Any]:
    """One chain's ν-gap certificate over three model sets, beside the true beam.

    Steps 1–3 of :func:`identify_design_run` with the same arguments and ``rng`` (in a
    sweep with ``seed_keys=("fs", "duration", "noise_std_um")``, the records, models and
    controllers of the chain study), and the bootstrap sets of
    :func:`robustness_prediction_run` (drawn first, in the same order). Then, from the
    same generator: the asymptotic sets (:func:`cvib.validation.asymptotic_models`,
    ``n_models`` draws), one record of the same chirp driven at the *control* patch
    (:meth:`cvib.sim.rig.Rig.run` with ``u_control``) and ``n_records`` more exciter
    records. Every figure is in the book's scaling (:data:`cvib.certificate.BOOK_SCALES`:
    outputs in units of 40 µm, commands in V).

    For each controller ``F`` designed on the model ``P̂`` (for ``"dm-robust"`` its own
    stable identification, :func:`robust_model`; a design with a computation delay is
    analysed behind it, :meth:`cvib.lqg.LQGDesign.loop_plant`), ``b = b(P̂, F)``
    (:func:`cvib.stability_margin`) and, for each set
    of :data:`CERTIFICATE_SETS` (its stable members only; ``"wide"``: the control
    patch's channel identified from its own record, the orders ``order ± 2`` of the
    chain's record at the same horizon, and the ``n_records`` other records' models),
    the largest ν-gap ``max δν(P̂, member)`` (:func:`cvib.nu_gap`) and whether every
    member is certified (``b`` above it). The truth: ``δν(P̂, P_true)`` for the true
    control channel (:meth:`cvib.sim.rig.Rig.plant` ``[0, 1]``) and for the exciter
    channel (``[0, 0]``, what the record measured), and the loop's radius on the control
    channel.

    Parameters
    ----------
    fs, duration, noise_std_um, rng, variants, order, horizon, weighting, estimator,
    chirp_hz, rms, q, w
        As :func:`identify_design_run`.
    n_models : int, default 20
        Bootstrap records, and asymptotic draws, per identification.
    n_records : int, default 2
        Other exciter records in the wide set.

    Returns
    -------
    dict
        ``identified``, and for each variant ``v``: ``v:b`` (``b(P̂, F)``, 0 if the loop
        on its model is unstable), ``v:gap_true`` and ``v:gap_exciter`` (ν-gaps from
        ``P̂`` to the true control and exciter channels), ``v:cert_true`` (``b`` above
        ``gap_true``: what a certificate with the truth in its set would say),
        ``v:rho`` and ``v:unstable`` (the loop on the true control channel), for each
        set ``s``: ``v:s_n`` (stable members), ``v:s_gap_min``, ``v:s_gap_max``,
        ``v:s_cert`` (every member certified; False for an empty set), ``v:s_covers``
        (``gap_true ≤ s_gap_max``: the set's ν-gap ball reaches the truth) and
        ``v:s_n_unstable`` (members on which the loop is actually unstable); the wide
        set's parts ``v:gap_ctrl``, ``v:gap_order-2``, ``v:gap_order+2`` and
        ``v:gap_records`` (the largest of the other records'; NaN where no stable
        model); and ``v:error`` (empty, or why there is no design or no set; its figures
        are then NaN).

    Examples
    --------
    >>> row = certificate_run(200.0, 20.0, 300.0, rng=0, n_models=3, n_records=1,
    ...                       variants=("lqg-hand",))
    >>> 0.0 < row["lqg-hand:b"] < 1.0, row["lqg-hand:unstable"]
    (True, False)
    >>> bool(row["lqg-hand:gap_exciter"] < row["lqg-hand:gap_true"])
    True
    """
    fs = check_positive("fs", fs)
    duration = check_positive("duration", duration)
    noise_std_um = check_positive("noise_std_um", noise_std_um, strict=False)
    order = check_integer("order", order, minimum=1)
    n_models = check_integer("n_models", n_models, minimum=1)
    n_records = check_integer("n_records", n_records, minimum=0)
    variants = tuple(check_choice("variants", v, VARIANTS) for v in variants)
    gen = check_rng("rng", rng, allow_none=True)
    chain = _chain(
        fs, duration, noise_std_um, gen, order, horizon, weighting, estimator, chirp_hz, rms
    )
    rec, true_ctrl, options, fit, why, _ = chain
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        true_exc = rig.Rig(fs).plant()[0, 0]
    scales = certificate.BOOK_SCALES
    designs: dict[str, Any] = {}
    for v in variants:  # the designs and the bootstrap sets, in robustness_prediction_run's order
        try:
            if v == "dm-robust":
                base = _robust_fit(rec.u, rec.y, fit, **options)
                dsg = _design(base, v, q, w)  # as robustness_prediction_run
            elif fit is None:
                raise _NoModel(why)
            else:
                base = fit
                dsg = _design(fit, v, q, w)
            if np.max(np.abs(base.poles)) >= 1.0:
                raise _NoModel("unstable identification: no model set")
        except (_NoModel, ValueError, np.linalg.LinAlgError) as exc:
            msg = str(exc) if isinstance(exc, _NoModel) else f"{type(exc).__name__}: {exc}"
            designs[v] = (None, None, msg[:160])
            continue
        designs[v] = (base, dsg, "")
    sets: dict[int, dict[str, list]] = {}
    bases = list({id(b): b for b, _, _ in designs.values() if b is not None}.values())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        for base in bases:
            boot = validation.bootstrap_models(
                base, rec.u, rec.y, n_models=n_models, rng=gen, stable=options["stable"]
            )
            sets[id(base)] = {"boot": list(boot.models)}
        for base in bases:
            asym = validation.asymptotic_models(base, rec.u, rec.y, n_models=n_models, rng=gen)
            sets[id(base)]["asym"] = list(asym.models)
        u = rec.u
        rec_c = rig.Rig(fs, noise_std_um=noise_std_um).run(np.zeros_like(u), u_control=u, rng=gen)
        others = [rig.Rig(fs, noise_std_um=noise_std_um).run(u, rng=gen) for _ in range(n_records)]
    records = (rec_c.u_control, rec_c.y, [(r.u, r.y) for r in others])
    for base in bases:
        wide = _wide_set(base, chain, records, options)
        sets[id(base)]["wide"] = _stable_models(wide.values())
        sets[id(base)]["parts"] = wide
    nan = math.nan
    row: dict[str, Any] = {"identified": fit is not None}
    gaps: dict[tuple[int, int], float] = {}

    def gap(p0, member):
        key = (id(p0), id(member))
        if key not in gaps:
            gaps[key] = certificate.nu_gap(p0, member, **scales)
        return gaps[key]

    for v in variants:
        base, dsg, err = designs[v]
        res: dict[str, Any] = {"error": err}
        if dsg is None:
            row |= {f"{v}:{k}": val for k, val in res.items()}
            continue
        p0 = dsg.model
        b = certificate.stability_margin(dsg, **scales)
        g_true = gap(p0, true_ctrl)
        rho = certificate.closed_loop_radius(dsg, true_ctrl)
        res |= {
            "b": b,
            "gap_true": g_true,
            "gap_exciter": gap(p0, true_exc),
            "cert_true": bool(b > g_true),
            "rho": rho,
            "unstable": bool(rho >= 1.0),
        }
        for s in CERTIFICATE_SETS:
            members = sets[id(base)][s]
            g = np.array([gap(p0, m.model) for m in members])
            n_bad = sum(certificate.closed_loop_radius(dsg, m.model) >= 1.0 for m in members)
            g_max = float(g.max()) if g.size else nan
            res |= {
                f"{s}_n": len(members),
                f"{s}_gap_min": float(g.min()) if g.size else nan,
                f"{s}_gap_max": g_max,
                f"{s}_cert": bool(g.size and b > g_max),
                f"{s}_covers": bool(g.size and g_true <= g_max),
                f"{s}_n_unstable": int(n_bad),
            }
        parts = sets[id(base)]["parts"]

        def part_gap(m, p0=p0):
            return gap(p0, m.model) if _stable_models([m]) else nan

        rec_gaps = [part_gap(parts[k]) for k in parts if k.startswith("record")]
        res |= {
            "gap_ctrl": part_gap(parts["ctrl"]),
            "gap_order-2": part_gap(parts["order-2"]),
            "gap_order+2": part_gap(parts["order+2"]),
            "gap_records": float(np.nanmax(rec_gaps)) if np.isfinite(rec_gaps).any() else nan,
        }
        row |= {f"{v}:{k}": val for k, val in res.items()}
    return row


class _Signals(NamedTuple):
    """The identification record of one chain: input ``u`` (V before the amplifier), ``y`` (µm)."""

    u: np.ndarray
    y: np.ndarray


class _Chain(NamedTuple):
    """The record, the true control channel and the identification of one chain."""

    rec: _Signals
    true_ctrl: control.StateSpace
    options: dict[str, Any]
    fit: Any
    why: str
    chosen: bool


def _chain(
    fs,
    duration,
    noise_std_um,
    rng,
    order,
    horizon,
    weighting,
    estimator,
    chirp_hz,
    rms,
    identify_channel="exciter",
    bench=None,
) -> _Chain:
    """Steps 1 and 2 of :func:`identify_design_run`: record and identification.

    ``identify_channel="exciter"`` drives the exciter patch with the chirp (the paper's
    experiment); ``"control"`` drives the control patch instead (exciter at rest), so the
    model is of the channel the controller actuates. The sensor noise is drawn the same
    way in both (same ``rng``: the same noise for the same seed).
    """
    identify_channel = check_choice("identify_channel", identify_channel, IDENTIFY_CHANNELS)
    dt = 1.0 / fs
    f0, f1 = (check_real("chirp_hz", c) for c in chirp_hz)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # aliasing of the higher modes: intended
        u = signals.chirp(duration, fs, f0_hz=f0, f1_hz=min(f1, 0.5 * fs), amplitude=rms * 2**0.5)
        implemented = bench is not None
        if not implemented:
            bench = rig.Rig(fs, noise_std_um=noise_std_um)
        if identify_channel == "exciter":
            rec = _Signals(u, bench.run(u, rng=rng).y)
        else:
            run = bench.run(np.zeros_like(u), u_control=u, rng=rng)
            rec = _Signals(run.u_control, run.y)
        true_ctrl = (bench if implemented else rig.Rig(fs)).plant()[0, 1]
    chosen = horizon is None  # report the horizon only when this run chose it
    if chosen:
        horizon = suggest_horizon(true_first_mode()[0], dt)
    options = {
        "dt": dt,
        "horizon": horizon,
        "weighting": weighting,
        "estimator": estimator,
        "feedthrough": False,
        # the chain as the paper runs it: an identification whose A is unstable fails the
        # chain (n4sid's default stable="auto" would quietly substitute a stable model; the
        # robust procedure asks for that explicitly, in ROBUST_FALLBACKS)
        "stable": False,
    }
    try:
        fit = n4sid(rec.u, rec.y, order, **options)
        why = ""
    except (ValueError, np.linalg.LinAlgError) as exc:  # no model: the chain fails here
        fit, why = None, f"no model: {type(exc).__name__}: {exc}"[:160]
    return _Chain(rec, true_ctrl, options, fit, why, chosen)


class _NoModel(Exception):
    """The chain's identification failed (its message is the row's error)."""


def long_form(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per (chain, variant) from the wide frame of :func:`identify_design_run`.

    Parameters
    ----------
    frame : pandas.DataFrame
        Rows of a sweep of :func:`identify_design_run` (columns ``"<variant>:<metric>"``).

    Returns
    -------
    pandas.DataFrame
        The chain's own columns, plus ``design`` (:data:`DESIGNS`), ``noise``
        (:data:`NOISE_MODELS`) and the metrics without their prefix; ``suppression_pct``
        is ``100 (1 − |S(35 Hz)|)``; ``outcome``, per variant: ``"no model"`` (that
        variant had no model to design on: its ``error`` starts with ``"no model"``; without
        an ``error`` column, the chain's ``identified`` is False), ``"no design"`` (the
        design raised, e.g. an unstable mode of the model that the input cannot move),
        ``"unstable"`` (on the true beam) or ``"stable"``. The chain's ``identified`` is
        its own 4th-order identification; ``"dm-robust"`` has its own fallback
        (:func:`robust_model`), so its loop may be stable in a chain that is not
        identified.

    Examples
    --------
    >>> import pandas as pd
    >>> wide = pd.DataFrame({"seed": [0], "lqg-hand:s35": [0.25], "lqg-hand:rho": [0.9]})
    >>> long_form(wide)[["design", "noise", "suppression_pct", "outcome"]].to_dict("records")
    [{'design': 'lqg', 'noise': 'hand', 'suppression_pct': 75.0, 'outcome': 'stable'}]

    A chain whose identification failed, where the robust procedure found its own model:

    >>> nan = float("nan")
    >>> wide = pd.DataFrame({"seed": [0], "identified": [False],
    ...     "lqg-hand:s35": [nan], "lqg-hand:unstable": [True],
    ...     "lqg-hand:error": ["no model: ValueError: ..."], "dm-robust:s35": [1e-15],
    ...     "dm-robust:unstable": [False], "dm-robust:error": [""]})
    >>> long_form(wide)[["noise", "outcome"]].to_dict("records")
    [{'noise': 'hand', 'outcome': 'no model'}, {'noise': 'robust', 'outcome': 'stable'}]
    """
    if not isinstance(frame, pd.DataFrame):
        raise TypeError(f"frame must be a pandas DataFrame, got {type(frame).__name__}")
    tagged = [c for c in frame.columns if ":" in c]
    base = frame.drop(columns=tagged)
    parts = []
    for v in VARIANTS:
        cols = [c for c in tagged if c.startswith(f"{v}:")]
        if not cols:
            continue
        part = frame[cols].rename(columns=lambda c: c.split(":", 1)[1])
        structure, noise = v.split("-")
        part = pd.concat([base, part], axis=1).assign(design=structure, noise=noise)
        parts.append(part)
    if not parts:
        raise ValueError("frame has no '<variant>:<metric>' columns of identify_design_run")
    out = pd.concat(parts, ignore_index=True)
    out["suppression_pct"] = 100.0 * (1.0 - out["s35"])
    none = pd.Series(False, index=out.index)
    if "error" in out:
        error = out["error"].astype(object).where(out["error"].notna(), "").astype(str)
        no_model, failed = error.str.startswith("no model"), error != ""
    else:  # no per-variant error: the chain's own identification decides
        no_model = ~out["identified"].astype(bool) if "identified" in out else none
        failed = none
    unstable = out["unstable"].astype(bool) if "unstable" in out else none
    out["outcome"] = np.select(
        [no_model, failed, unstable], ["no model", "no design", "unstable"], "stable"
    )
    return out


# --------------------------------------------------------------------------------------
# Accuracy of subspace identification on a known two-mode beam
# --------------------------------------------------------------------------------------
def two_mode_beam(
    fs: float = 1000.0,
    frequencies_hz: tuple[float, ...] | None = None,
    zeta: float = TWO_MODE_ZETA,
) -> control.StateSpace:
    """Discrete (ZOH) model of a cantilever's tip force → tip displacement, two modes.

    ``G(s) = Σ_k ω₁² / (s² + 2 ζ ω_k s + ω_k²)``: mass-normalised modes with equal tip
    participation (as for a uniform cantilever, whose normalised mode shapes are all ±2 at
    the tip), scaled to unit static gain of the first mode.

    Parameters
    ----------
    fs : float, default 1000
        Sample rate, Hz.
    frequencies_hz : tuple of float, optional
        Natural frequencies, Hz (below the Nyquist frequency); default :func:`two_mode_hz`.
    zeta : float, default :data:`TWO_MODE_ZETA`
        Damping ratio of every mode.

    Returns
    -------
    control.StateSpace
        Discrete, ``dt = 1 / fs``, ``2 · len(frequencies_hz)`` states.

    Examples
    --------
    >>> sysd = two_mode_beam(1000.0)
    >>> sysd.nstates, sysd.dt
    (4, 0.001)
    """
    fs = check_positive("fs", fs)
    zeta = check_positive("zeta", zeta)
    if frequencies_hz is None:
        frequencies_hz = two_mode_hz()
    freqs = [check_positive("frequencies_hz", f) for f in frequencies_hz]
    if not freqs or max(freqs) >= 0.5 * fs:
        raise ValueError(f"frequencies_hz must be below the Nyquist frequency {0.5 * fs:g} Hz")
    w1 = 2 * np.pi * freqs[0]
    A = np.zeros((2 * len(freqs), 2 * len(freqs)))
    B = np.zeros((2 * len(freqs), 1))
    C = np.zeros((1, 2 * len(freqs)))
    for k, f in enumerate(freqs):
        wk = 2 * np.pi * f
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0.0, 1.0], [-(wk**2), -2 * zeta * wk]]
        B[2 * k + 1, 0] = w1**2
        C[0, 2 * k] = 1.0
    return control.c2d(control.ss(A, B, C, 0.0), 1.0 / fs, method="zoh")


def two_mode_record(
    n_samples: int,
    snr_db: float,
    *,
    rng: np.random.Generator | int | None,
    fs: float = 1000.0,
) -> tuple[np.ndarray, np.ndarray]:
    """White input through :func:`two_mode_beam`, white output noise at ``snr_db``.

    Parameters
    ----------
    n_samples : int
        Record length (>= 100).
    snr_db : float
        ``10 log10(var(y₀) / var(e))`` of the noise-free output ``y₀`` and the noise ``e``.
    rng : numpy.random.Generator or int
        Source of input and noise.
    fs : float, default 1000
        Sample rate, Hz.

    Returns
    -------
    (u, y) : tuple of numpy.ndarray
        Input (unit variance) and noisy output, ``n_samples`` each.

    Examples
    --------
    >>> u, y = two_mode_record(1000, 20.0, rng=0)
    >>> u.shape, y.shape
    ((1000,), (1000,))
    """
    n_samples = check_integer("n_samples", n_samples, minimum=100)
    snr_db = check_real("snr_db", snr_db)
    gen = check_rng("rng", rng, allow_none=True)
    sysd = two_mode_beam(fs)
    A, B, C, D = (np.asarray(m, float) for m in (sysd.A, sysd.B, sysd.C, sysd.D))
    num, den = scipy.signal.ss2tf(A, B, C, D)
    u = gen.standard_normal(n_samples)
    y0 = scipy.signal.lfilter(num[0], den, u)
    e = gen.standard_normal(n_samples) * np.std(y0) * 10.0 ** (-snr_db / 20.0)
    return u, y0 + e


def _options(horizon: int | None, weighting: str, estimator: str) -> dict[str, Any]:
    """The :func:`cvib.n4sid` options of one accuracy run, all explicit but a None horizon."""
    opts: dict[str, Any] = {"weighting": weighting, "estimator": estimator, "feedthrough": False}
    if horizon is not None:
        opts["horizon"] = check_integer("horizon", horizon, minimum=2)
    return opts


def _first_mode_errors(u, y, order: int, fs: float, opts, truth) -> dict[str, Any]:
    """Identify ``(u, y)`` with ``opts``; the first mode's errors against ``truth`` (f₁, ζ₁)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # poor excitation / noise floor notes
        fit = n4sid(u, y, order, dt=1.0 / fs, **opts)
    mode = _first_mode(fit, 1.0 / fs, truth)
    row: dict[str, Any] = {k: mode[k] for k in ("f1_err_pct", "zeta1_err_pct")}
    if "horizon" not in opts:  # left to cvib.n4sid's default: say what it chose
        row["horizon"] = int(fit.horizon)
    return row


def accuracy_run(
    n_samples: int,
    snr_db: float,
    horizon: int | None = None,
    *,
    rng: np.random.Generator | int | None,
    weighting: str = "n4sid",
    estimator: str = "states",
    fs: float = 1000.0,
    order: int = 4,
) -> dict[str, Any]:
    """First-mode errors of one identification of :func:`two_mode_beam` by :func:`cvib.n4sid`.

    Parameters
    ----------
    n_samples : int
        Record length.
    snr_db : float
        Output SNR in dB (:func:`two_mode_record`).
    horizon : int, optional
        Block rows; None leaves the choice to :func:`cvib.n4sid`'s default.
    rng : numpy.random.Generator or int
        Source of the record.
    weighting, estimator : str, default "n4sid", "states"
        Options of :func:`cvib.n4sid` (the paper's eq. (8) is ``"states"``).
    fs : float, default 1000
        Sample rate, Hz.
    order : int, default 4
        Model order (the true one).

    Returns
    -------
    dict
        ``f1_err_pct`` and ``zeta1_err_pct`` (relative errors of the identified pair
        nearest the first of :func:`two_mode_hz`, %; NaN if the model has no complex pair)
        and, only when `horizon` is None, ``horizon``, the one :func:`cvib.n4sid` chose (a
        given horizon is the caller's own setting, so a sweep has one ``horizon`` column).

    Examples
    --------
    >>> row = accuracy_run(20_000, 20.0, 20, rng=0)
    >>> abs(row["f1_err_pct"]) < 0.1, sorted(row)
    (True, ['f1_err_pct', 'zeta1_err_pct'])
    >>> accuracy_run(20_000, 20.0, rng=0)["horizon"]  # cvib.n4sid's default at 1 kHz
    77
    """
    u, y = two_mode_record(n_samples, snr_db, rng=rng, fs=fs)
    opts = _options(horizon, weighting, estimator)
    return _first_mode_errors(u, y, order, fs, opts, (two_mode_hz()[0], TWO_MODE_ZETA))


def rig_accuracy_run(
    horizon: int | None = None,
    *,
    rng: np.random.Generator | int | None,
    duration: float = 20.0,
    noise_std_um: float = rig.NOISE_STD_UM,
    weighting: str = "moesp",
    estimator: str = "output-error",
    fs: float = 1000.0,
    order: int = 4,
) -> dict[str, Any]:
    """First-mode errors of one identification on the virtual rig (chirp 0–100 Hz).

    The chirp of :func:`identify_design_run` (1 V RMS before the amplifier) through the
    rig's beam (3 modes) and the sensor's moving average; errors against
    :func:`true_first_mode`.

    Parameters
    ----------
    horizon : int, optional
        Block rows; None leaves the choice to :func:`cvib.n4sid`'s default.
    rng : numpy.random.Generator or int
        Source of the sensor noise.
    duration, noise_std_um : float, default 20 s, the rig's 1 µm
        Record length and sensor noise per internal sample.
    weighting, estimator : str, default "moesp", "output-error"
        Options of :func:`cvib.n4sid`.
    fs : float, default 1000
        Sample rate, Hz.
    order : int, default 4
        Model order.

    Returns
    -------
    dict
        ``f1_err_pct``, ``zeta1_err_pct`` (%) and, when `horizon` is None, ``horizon`` (see
        :func:`accuracy_run`).

    Examples
    --------
    >>> row = rig_accuracy_run(40, rng=0, duration=5.0)
    >>> abs(row["f1_err_pct"]) < 0.5, "horizon" in row
    (True, False)
    """
    fs = check_positive("fs", fs)
    opts = _options(horizon, weighting, estimator)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        u = signals.chirp(duration, fs, f0_hz=0.0, f1_hz=min(100.0, 0.5 * fs), amplitude=2**0.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        rec = rig.Rig(fs, noise_std_um=noise_std_um).run(u, rng=rng)
    return _first_mode_errors(rec.u, rec.y, order, fs, opts, true_first_mode())


def summarize(values: Iterable[float], *, quantiles: Iterable[float] = (0.05, 0.5, 0.95)):
    """Quantiles of the finite values and the count of the others (NaN = undefined).

    Parameters
    ----------
    values : iterable of float
    quantiles : iterable of float, default (0.05, 0.5, 0.95)

    Returns
    -------
    dict
        ``q05``, ``q50``, ``q95`` (names from the quantiles, NaN when no finite value) and
        ``n_undefined``.

    Examples
    --------
    >>> summarize([1.0, 2.0, 3.0, float("nan")])
    {'q05': 1.1, 'q50': 2.0, 'q95': 2.9, 'n_undefined': 1}
    """
    x = np.asarray(list(values), dtype=float)
    finite = x[np.isfinite(x)]
    out: dict[str, float] = {}
    for p in quantiles:
        key = f"q{round(100 * p):02d}"
        out[key] = float(np.quantile(finite, p)) if finite.size else math.nan
    out["n_undefined"] = int(x.size - finite.size)
    return out


# --------------------------------------------------------------------------------------
# What made a stored study (for its sidecar and its re-verification)
# --------------------------------------------------------------------------------------
def blas_kernels() -> list[str]:
    """The BLAS libraries loaded in this process and their kernels, e.g. ``["openblas Haswell"]``.

    A stored study rerun with the same kernels (and package versions, one BLAS thread)
    gives the same bits; with other kernels only the rounding differs. NumPy's and SciPy's
    linear algebra are loaded first, so both their libraries are listed.

    Returns
    -------
    list of str
        Sorted, distinct ``"<library> <kernel>"`` strings (:func:`threadpoolctl.threadpool_info`).

    Examples
    --------
    >>> kernels = blas_kernels()
    >>> isinstance(kernels, list) and all(isinstance(k, str) for k in kernels)
    True
    """
    import scipy.linalg  # noqa: F401 (load SciPy's BLAS too)
    import threadpoolctl

    found = {
        f"{info.get('internal_api', '?')} {info.get('architecture', '?')}"
        for info in threadpoolctl.threadpool_info()
        if info.get("user_api") == "blas"
    }
    return sorted(found)


class LoopPoles(NamedTuple):
    """Where the spectral radius of a loop comes from (:func:`loop_poles`)."""

    #: Spectral radius of the closed loop (its largest pole modulus).
    rho: float
    #: Largest modulus of the closed-loop poles the controller moved (farther than ``tol``
    #: from every pole of the plant); NaN if it moved none.
    rho_moved: float
    #: Largest modulus of the closed-loop poles left at a pole of the plant; NaN if none.
    rho_kept: float
    #: The plant pole that ``rho_kept`` sits at (NaN if none): compare it with
    #: ``exp(s_k Δt)`` of the beam's modes to name the mode (a mode above ``fs / 2`` is
    #: aliased, so the pole alone does not tell its frequency).
    kept_pole: complex
    #: Smallest distance of a moved pole from the plant's poles, and largest distance of a
    #: kept one: the gap that makes the split unambiguous.
    gap: tuple[float, float]


def loop_poles(dsg, plant: control.StateSpace, *, tol: float = 1e-3) -> LoopPoles:
    """Split the closed-loop poles of ``dsg`` on ``plant`` into the moved and the kept.

    The loop is closed through the design's own delay (:meth:`cvib.lqg.LQGDesign.loop_plant`).

    A closed-loop pole within ``tol`` of a pole of the plant is one the controller left in
    place (a mode it neither sees nor drives, such as the rig's second mode at 205 Hz,
    aliased to 5.5 Hz at ``fs = 200`` Hz, whose modulus ``exp(−ζ₂ ω₂ Δt)`` is then a floor
    under the loop's spectral radius); the others are the poles the controller placed.
    Plant poles at ``z = 0`` (pure delays: the sensor's moving average) are left out, as
    their cluster is defective and its eigenvalues are not resolved to ``tol``.

    Parameters
    ----------
    dsg : LQGDesign
        The design (its ``controller``, negative feedback ``u = −F y``).
    plant : control.StateSpace
        Discrete SISO plant, same sample time.
    tol : float, default 1e-3
        Distance in the z-plane below which a closed-loop pole is a plant pole left in
        place.

    Returns
    -------
    LoopPoles

    Examples
    --------
    Chapter 4's design, identified from a clean 30 s chirp at 200 Hz, on the true beam:

    >>> import warnings
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", UserWarning)
    ...     u = signals.chirp(30.0, 200.0, f0_hz=0.0, f1_hz=100.0, amplitude=2**0.5)
    ...     rec = rig.Rig(200.0).run(u, rng=0)
    ...     fit = n4sid(rec.u, rec.y, 4, dt=0.005, horizon=16, feedthrough=False)
    ...     plant = rig.Rig(200.0).plant()[0, 1]
    >>> dsg = lqg.design(fit.model, *lqg.output_weighting(fit.model, HAND_Q, HAND_W))
    >>> split = loop_poles(dsg, plant)
    >>> modes = rig.Rig(200.0).beam.modal_model(3)
    >>> w, zeta = modes.omegas, modes.damping_ratios
    >>> z_modes = np.exp(0.005 * w * (-zeta + 1j * np.sqrt(1 - zeta**2)))
    >>> int(np.argmin(np.abs(z_modes - split.kept_pole)))  # the second mode, 205 Hz
    1
    >>> round(split.rho_kept, 4), round(split.rho_moved, 4)  # e^(−ζ₂ω₂Δt), the controller's
    (0.9375, 0.9992)
    """
    tol = check_positive("tol", tol)
    closed = control.feedback(dsg.loop_plant(plant), dsg.controller)  # its own delay
    cl = np.linalg.eigvals(np.asarray(closed.A, dtype=float))
    op = np.linalg.eigvals(np.asarray(plant.A, dtype=float))
    op = op[np.abs(op) > 1e-6]
    cl = cl[np.abs(cl) > 1e-6] if op.size else cl
    dist = (
        np.min(np.abs(cl[:, None] - op[None, :]), axis=1) if op.size else np.full(cl.size, np.inf)
    )
    kept, moved = cl[dist < tol], cl[dist >= tol]
    nan = math.nan
    rho = float(np.max(np.abs(cl))) if cl.size else 0.0
    rho_kept = float(np.max(np.abs(kept))) if kept.size else nan
    kept_pole = complex(nan, nan)
    if kept.size:
        z = kept[np.argmax(np.abs(kept))]
        kept_pole = complex(op[np.argmin(np.abs(op - z))])
    return LoopPoles(
        rho=rho,
        rho_moved=float(np.max(np.abs(moved))) if moved.size else nan,
        rho_kept=rho_kept,
        kept_pole=kept_pole,
        gap=(
            float(np.min(dist[dist >= tol])) if moved.size else nan,
            float(np.max(dist[dist < tol])) if kept.size else nan,
        ),
    )


# --------------------------------------------------------------------------------------
# Hardware in the loop (chapter 12, "The loop as it runs")
# --------------------------------------------------------------------------------------
#: The hardware-in-the-loop run of chapter 12 ("The loop as it runs"): the rig's rate,
#: the PRBS identification record (s, V before the amplifier), the runs' lengths (s),
#: the saturating burst (multiple of the steady onset of saturation, s) and the recovery
#: threshold (µm).
HIL = {
    "fs": 200.0,
    "prbs_s": 60.0,
    "prbs_v": 1.0,
    "run_s": 20.0,
    "burst_x_onset": 3.0,
    "burst_s": 3.0,
    "burst_start_s": 5.0,
    "recovered_um": 1.0,
    "window_s": 0.5,
}


class HILResult(NamedTuple):
    """What :func:`hardware_in_the_loop` measured (amplitudes in µm, times in s)."""

    fit: Any  # the identified control channel
    budget: BudgetDesign  # the design, with the core's defaults
    source: str  # the exported C
    runner: str  # "compiled C (gcc)" or "float64 reference (no gcc)"
    steady: Any  # ClosedLoopRecord: the 35 Hz disturbance, the exported code in the loop
    linear: Any  # the same on an ideal implementation: the linear loop
    open_amplitude: float  # the disturbance's 35 Hz amplitude at the sensor, open loop
    steady_amplitude: float  # its residual with the controller, last quarter
    rms_db: float  # 20 log10 of the RMS of the HIL response over the linear one's
    burst: Any  # ClosedLoopRecord with the saturating burst, anti-windup
    burst_blind: Any  # the same controller with its state blind to the clip
    recovery_s: float  # time from the burst's end until <= recovered_um (anti-windup)
    recovery_blind_s: float  # the same without anti-windup (inf: not within the run)
    onset_um: float  # open-loop amplitude at which the steady command reaches the limit
    burst_um: float  # the burst's open-loop amplitude


def sliding_amplitude(y: np.ndarray, t: np.ndarray, f_hz: float, window_s: float):
    """The ``f_hz`` amplitude of ``y`` in consecutive windows (:func:`lock_in_amplitude`).

    Parameters
    ----------
    y, t : numpy.ndarray
        The signal and its sample times (s, uniform).
    f_hz : float
        The frequency, Hz.
    window_s : float
        Window length, s.

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        The windows' end times (s) and the amplitudes.

    Examples
    --------
    >>> t = np.arange(400) / 200.0
    >>> ends, amps = sliding_amplitude(np.sin(2 * np.pi * 35.0 * t), t, 35.0, 0.5)
    >>> ends.size, bool(np.allclose(amps, 1.0))
    (4, True)
    """
    n = max(4, round(window_s / (t[1] - t[0])))
    ends, amps = [], []
    for k in range(n, t.size + 1, n):
        ends.append(float(t[k - 1]))
        amps.append(lock_in_amplitude(y[k - n : k], t[k - n : k], f_hz))
    return np.array(ends), np.array(amps)


def recovery_time(run, after_s: float, f_hz: float, threshold: float, window_s: float):
    """Seconds after ``after_s`` until the ``f_hz`` amplitude of ``run.y_true`` stays at or
    below ``threshold`` to the end of the run.

    Parameters
    ----------
    run : cvib.sim.rig.ClosedLoopRecord
        The run.
    after_s : float
        From when, s (the end of a burst).
    f_hz : float
        The frequency, Hz.
    threshold : float
        The amplitude, in the unit of ``y_true``.
    window_s : float
        The windows of :func:`sliding_amplitude`, s.

    Returns
    -------
    float
        The time in s, to the end of the first window of a settled run (so up to one
        window late; inf if it never settles).

    Examples
    --------
    >>> from types import SimpleNamespace
    >>> t = np.arange(2000) / 200.0
    >>> y = np.where(t < 6.0, 5.0, 0.1) * np.sin(2 * np.pi * 35.0 * t)
    >>> recovery_time(SimpleNamespace(t=t, y_true=y), 5.0, 35.0, 1.0, 0.5)  # window ends
    1.495
    """
    ends, amps = sliding_amplitude(run.y_true, run.t, f_hz, window_s)
    later = ends > after_s
    bad = np.flatnonzero(later & (amps > threshold))
    if bad.size == 0:
        return float(max(window_s, 0.0))
    if bad[-1] == ends.size - 1:
        return math.inf
    return float(ends[bad[-1] + 1] - after_s)


def hardware_in_the_loop(*, seed: int = 0, compiled: bool = True) -> HILResult:
    """The user path of chapter 12 ("The loop as it runs"): the exported C against the rig.

    1. A PRBS of :data:`HIL` drives the control patch of :func:`implemented_rig` (the
       rig's own sensor noise, the anti-alias filter, the 16-bit ADC): the record the
       lab takes.
    2. :func:`cvib.n4sid` with its defaults identifies the control channel;
       :func:`cvib.design_for_budget` with its defaults designs for the paper's 35 Hz,
       20 µm disturbance, the identified innovation variance and the ±200 V / ×30 budget.
    3. :func:`cvib.export_controller` writes the C; :func:`cvib.sim.hil.compile_controller`
       compiles it with ``CVIB_U_MAX`` = 200 V / 30 (``compiled=False``, or no gcc: the
       float64 reference :class:`cvib.export.ExportedController` instead, said in
       ``runner``).
    4. :meth:`cvib.sim.rig.Rig.run_closed_loop` runs it on the raw reading against the
       disturbance through the exciter; the same loop with an ideal implementation
       (no limit, ADC or offset; the float64 reference) is the linear prediction.
    5. A burst of :data:`HIL` ``burst_x_onset`` times the steady onset of saturation,
       ``burst_s`` long, saturates the amplifier; the recovery time is measured with
       anti-windup (the export) and with the same controller blind to the clip.

    Parameters
    ----------
    seed : int, default 0
        Seed of the PRBS and the sensor noise.
    compiled : bool, default True
        Run the compiled C (needs gcc).

    Returns
    -------
    HILResult

    Examples
    --------
    >>> r = hardware_in_the_loop(compiled=False)  # the float64 reference of the C
    >>> r.runner, bool(r.steady_amplitude < 0.05 * r.open_amplitude)
    ('float64 reference (no gcc)', True)
    """
    from ..export import ExportedController, export_controller
    from ..sim import hil
    from ..subspace import n4sid as identify

    p = HIL
    fs = p["fs"]
    bench = implemented_rig(fs, rig.NOISE_STD_UM)
    rng = np.random.default_rng(seed)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the 205 Hz mode aliases at 200 Hz
        u_id = signals.prbs(p["prbs_s"], fs, amplitude=p["prbs_v"], rng=rng)
        rec = bench.run(np.zeros_like(u_id), u_control=u_id, rng=rng)
        fit = identify(rec.u_control, rec.y, dt=1.0 / fs)
        plant = bench.plant()
    claims = paper.claims()
    amplitude = float(claims["disturbance_35hz_open_loop_amplitude"])
    f_d = disturbance_hz()
    u_max = rig.VOLTAGE_LIMIT_V / rig.AMPLIFIER_GAIN
    budget = design_for_budget(
        fit,
        u_peak=u_max,
        disturbance_hz=f_d,
        disturbance_amplitude=amplitude,
        noise_variance=float(np.asarray(fit.RN).item()),
    )
    source = export_controller(budget.design, "c")
    runner = "float64 reference (no gcc)"
    step = ExportedController(export_controller(budget.design, "json"), u_max=u_max)
    if compiled:
        step = hil.compile_controller(source, dt=1.0 / fs, u_max=u_max)
        runner = "compiled C (gcc)"
    g_exc = abs(complex(frequency_response(plant[0, 0], f_d)))
    g_ctl = abs(complex(frequency_response(plant[0, 1], f_d)))
    t = np.arange(round(p["run_s"] * fs)) / fs
    drive = amplitude / g_exc * np.sin(2 * np.pi * f_d * t)
    quarter = slice(-t.size // 4, None)
    noise_seed = int(rng.integers(2**31))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        steady = bench.run_closed_loop(step, drive, rng=noise_seed)
        ideal = rig.Rig(fs, noise_std_um=rig.NOISE_STD_UM, anti_alias_hz=bench.anti_alias_hz)
        linear = ideal.run_closed_loop(
            ExportedController(budget.design), drive, reading="zeroed", rng=noise_seed
        )
        open_loop = bench.run(drive, rng=noise_seed)
    open_amplitude = lock_in_amplitude(open_loop.y_true[quarter], t[quarter], f_d)
    steady_amplitude = lock_in_amplitude(steady.y_true[quarter], t[quarter], f_d)
    rms = lambda y: float(np.sqrt(np.mean(np.square(y))))  # noqa: E731
    rms_db = 20.0 * math.log10(rms(steady.y_true) / rms(linear.y_true))
    # the burst: the steady command at the limit is reached at onset_um of disturbance
    onset_um = rig.VOLTAGE_LIMIT_V / rig.AMPLIFIER_GAIN * g_ctl
    burst_um = p["burst_x_onset"] * onset_um
    envelope = np.full(t.size, amplitude)
    start, stop = p["burst_start_s"], p["burst_start_s"] + p["burst_s"]
    envelope[(t >= start) & (t < stop)] = burst_um
    burst_drive = envelope / g_exc * np.sin(2 * np.pi * f_d * t)
    blind = ExportedController(
        export_controller(budget.design, "json"), u_max=u_max, anti_windup=False
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        burst = bench.run_closed_loop(step, burst_drive, rng=noise_seed)
        burst_blind = bench.run_closed_loop(blind, burst_drive, rng=noise_seed)
    args = (stop, f_d, p["recovered_um"], p["window_s"])
    return HILResult(
        fit=fit,
        budget=budget,
        source=source,
        runner=runner,
        steady=steady,
        linear=linear,
        open_amplitude=open_amplitude,
        steady_amplitude=steady_amplitude,
        rms_db=rms_db,
        burst=burst,
        burst_blind=burst_blind,
        recovery_s=recovery_time(burst, *args),
        recovery_blind_s=recovery_time(burst_blind, *args),
        onset_um=onset_um,
        burst_um=burst_um,
    )
