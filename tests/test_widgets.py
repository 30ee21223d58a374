"""cvib.book.views, widgets and static_explorers: the views against the modules they summarise, the
explorers' guarded updates (no stale numbers, errors shown, bad values refused) and the
static pages' structure. The browser tests are tests/test_jupyterlab.py (live) and
tests/test_static_explorers.py (static pages)."""

import json
import re

import matplotlib
import numpy as np
import pytest

import cvib
import cvib.book
import cvib.book.views
from cvib import loop, lqg
from cvib.book import protocol, static_explorers, views, widgets

matplotlib.use("Agg")

MODEL = cvib.book.paper.published_model(0.005)


# --------------------------------------------------------------------------------- views
@pytest.mark.parametrize(
    ("s", "text"),
    [
        (0.05, "suppressed 95.0 %"),
        (0.989, "suppressed 1.1 %"),
        (0.995, "unchanged"),
        (1.0, "unchanged"),
        (1.011, "amplified ×1.01"),
        (2.364, "amplified ×2.36"),
    ],
)
def test_ratio_phrase(s, text):
    assert views.ratio_phrase(s) == text


def test_ratio_phrase_refuses_a_negative_ratio():
    with pytest.raises(ValueError, match="s must be"):
        views.ratio_phrase(-0.1)


def test_lqg_view_agrees_with_the_lqg_module():
    v = views.lqg_view(MODEL, 0.1, 1e8, "predictor", disturbances=(35.0, 50.0))
    d = lqg.design(MODEL, *lqg.output_weighting(MODEL, 0.1, 1e8), estimator="predictor")
    f = np.linspace(0.0, 100.0, views.LQG_POINTS)
    np.testing.assert_allclose(v.f_hz, f)
    np.testing.assert_allclose(v.s_abs, np.abs(loop.sensitivity(d, f)), rtol=1e-12)
    np.testing.assert_allclose(v.s_disturbances, np.abs(loop.sensitivity(d, [35.0, 50.0])))
    np.testing.assert_allclose(v.band_hz, loop.suppression_band(d, n_points=f.size))
    assert v.peak == pytest.approx(np.abs(loop.sensitivity(d, f)).max())
    assert v.band_edge_hz == v.band_hz[1]


def test_a_design_that_suppresses_nothing_has_no_band_edge():
    # q = 1e-8: |S| = 1 to within 1e-6 everywhere, yet a hair below 1 near the resonance
    v = views.lqg_view(MODEL, 1e-8, 1e4)
    assert np.abs(v.s_abs - 1).max() < views.SUPPRESSION_TOL
    assert v.band_hz is None and v.band_edge_hz is None
    assert v.summary.startswith("no suppression")
    assert "35 Hz: |S| 1.000, unchanged" in v.summary


def test_amplification_is_written_as_a_factor_not_a_negative_percentage():
    v = views.lqg_view(MODEL, 1e6, 1e8)  # the cheap-control limit amplifies 50 Hz
    s50 = v.s_disturbances[1]
    assert s50 > 1.5
    assert f"amplified ×{s50:.2f}" in v.summary
    assert not re.search(r"-\d+(\.\d+)? ?%", v.summary)


def test_a_loop_that_does_not_settle_shows_no_abs_s(monkeypatch):
    # an LQG design is stable on its own model; a stand-in whose closed loop is not shows
    # what the views and both explorers do then: a flag and NaN, never a number
    from types import SimpleNamespace

    fake = SimpleNamespace(closed_loop_poles=np.array([1.0078, 0.5]))
    monkeypatch.setattr(views._LQGViews, "_design", lambda self, q, w, est: fake)
    v = views.lqg_view(MODEL, 0.1, 1e8)
    assert not v.stable and v.spectral_radius == pytest.approx(1.0078)
    assert np.all(np.isnan(v.s_abs)) and np.all(np.isnan(v.s_disturbances))
    assert np.isnan(v.peak) and np.isnan(v.peak_hz) and v.band_hz is None
    assert v.summary == "unstable loop (closed-loop radius 1.0078): no |S|"
    stage, parts, peak_text = widgets._lqg_stage(None)
    widgets._draw_lqg(stage, parts, peak_text, v, False)
    assert peak_text.get_text() == v.summary
    assert len(parts["peak"].get_xdata()) == 0
    x = static_explorers.lqg_static_explorer(
        MODEL, q_values=[1.0], w_values=[1e4], estimators=("current",)
    )
    assert "closed-loop radius 1.0078" in x.html
    assert not re.search(r"\bnan\b", x.html, re.IGNORECASE)
    assert views.lqg_view(MODEL, 0.1, 1e8).stable is False  # (still the stand-in)
    monkeypatch.undo()
    real = views.lqg_view(MODEL, 0.1, 1e8)
    assert real.stable and real.spectral_radius < 1 and np.isfinite(real.peak)


def test_lqg_view_refuses_bad_weights_and_models():
    with pytest.raises(ValueError, match="q must be"):
        views.lqg_view(MODEL, 0.0, 1.0)
    with pytest.raises(ValueError, match="estimator"):
        views.lqg_view(MODEL, 1.0, 1.0, "kalman")
    import control

    mimo = control.ss(MODEL.A, np.hstack([MODEL.B, MODEL.B]), MODEL.C, 0, 0.005)
    with pytest.raises(ValueError, match="model"):
        views.lqg_view(mimo, 1.0, 1.0)


def test_identification_view_is_the_protocol_run():
    v = views.identification_view("PRBS", 200.0, duration=4.0, seed=3)
    kind, f0, f1 = views.IDENTIFICATION_EXCITATIONS["PRBS"]
    with pytest.warns(UserWarning):  # 200 Hz aliases the second mode
        trial = protocol.identification_trial(
            kind, 200.0, f0=f0, f1=f1, rng=3, duration=4.0, validation_duration=2.0
        )
    assert v.metrics == pytest.approx(trial.metrics(), rel=1e-9)
    assert v.horizon == trial.identified.horizon
    assert any("alias" in w for w in v.warnings)
    assert "fit " in v.summary and "RMSE " in v.summary and "fs 200 Hz" in v.summary


def test_identification_view_refuses_unknown_excitations():
    with pytest.raises(ValueError, match="excitation must be one of"):
        views.identification_view("sine")


def test_advice_names_controls_that_exist():
    msg = "the input is not persistently exciting of order 2·horizon = 154: rank 101 of 154"
    assert "'auto horizon'" in views.advise(msg)
    assert "richer excitation" in views.advise(msg, live=False)
    assert "horizon is a control of the live explorer" in views.advise(msg, live=False)
    assert views.advise("something else") == "something else"


# ----------------------------------------------------------------------- live explorers
ipywidgets = pytest.importorskip("ipywidgets")


def _lqg_parts(box):
    (q, w), (est, axis) = box.children[0].children, box.children[1].children
    return q, w, est, axis, box.children[2], box.children[3]


def test_lqg_explorer_runs_with_no_arguments_and_updates_every_control():
    box = widgets.lqg_explorer(targets={35.0: 0.05, 50.0: 2.0})
    q, w, est, axis, text, image = _lqg_parts(box)
    assert q.continuous_update is False and w.continuous_update is False
    assert bytes(image.value).startswith(b"\x89PNG")
    for control, value in ((q, 1e-4), (w, 1e2), (est, "predictor")):
        before = (text.value, image.value)
        control.value = value
        assert text.value != before[0] and image.value != before[1]
        assert "Error" not in text.value
    before = text.value, image.value
    axis.value = "log"  # the same numbers on another axis
    assert text.value == before[0] and image.value != before[1]


def test_lqg_explorer_says_no_suppression_and_draws_no_band():
    box = widgets.lqg_explorer(q=1e-8)
    text = box.children[2].value
    assert text.startswith("no suppression") and "band edge" not in text


def test_lqg_explorer_clamps_values_outside_its_sliders():
    box = widgets.lqg_explorer()
    q, w, *_, text, _ = _lqg_parts(box)
    q.value = 1e30
    assert q.value == pytest.approx(1e6)
    w.value = 1e-30
    assert w.value == pytest.approx(1e-6)
    assert "No result" not in text.value


def test_a_failing_update_shows_its_message_and_leaves_no_stale_numbers(monkeypatch):
    box = widgets.lqg_explorer()
    q, _, _, _, text, image = _lqg_parts(box)
    good_text, good_image = text.value, image.value

    def broken(*args, **kwargs):
        raise ValueError("the regulator Riccati equation has no stabilising solution")

    monkeypatch.setattr(widgets.lqg, "design", broken)
    q.value = 3e-3  # not cached: recomputed, fails
    assert "No result for these settings" in text.value
    assert "Riccati" in text.value and "band edge" not in text.value
    assert image.value != good_image
    monkeypatch.undo()
    q.value = 1.0  # back to a cached good view
    assert text.value == good_text


def _id_parts(box):
    exc, rate, seed = box.children[0].children
    noise, order, length = box.children[1].children
    auto, rows = box.children[2].children
    return exc, rate, seed, noise, order, length, auto, rows, box.children[3], box.children[4]


@pytest.fixture(scope="module")
def id_box():
    return widgets.identification_explorer(excitation="PRBS", fs=200, duration=3.0)


def test_identification_explorer_shows_integer_rates_fit_and_rmse(id_box):
    _, rate, *_, text, image = _id_parts(id_box)
    assert [label for label, _ in rate.options] == ["1000", "500", "200"]
    assert re.search(r"fit \d+\.\d %", text.value) and "RMSE" in text.value
    assert "fs 200 Hz" in text.value and bytes(image.value).startswith(b"\x89PNG")


def test_identification_explorer_reacts_to_every_control(id_box):
    exc, rate, seed, noise, order, length, auto, rows, text, image = _id_parts(id_box)
    changes = [
        (exc, "white Gaussian noise"),
        (rate, 500.0),
        (seed, 7),
        (noise, 10.0),
        (order, 2),
        (length, 4.0),
    ]
    for control, value in changes:
        before = text.value, image.value
        control.value = value
        assert text.value != before[0], control.description
        assert image.value != before[1], control.description
    assert rows.value == 39  # the slider shows the automatic horizon: 2.5 periods at 500 Hz
    auto.value = False
    before = text.value
    rows.value = 20
    assert "horizon 20" in text.value and text.value != before
    auto.value = True
    assert rows.value == 39 and "horizon 39" in text.value


def test_the_auto_box_disables_the_horizon_slider_in_the_browser(monkeypatch):
    """One browser-side link (no kernel round trip); the kernel never sets `disabled`."""
    made = []
    real = ipywidgets.jsdlink
    monkeypatch.setattr(ipywidgets, "jsdlink", lambda s, t: made.append((s, t)) or real(s, t))
    box = widgets.identification_explorer(excitation="PRBS", fs=200, duration=2.0)
    *_, auto, rows, _, _ = _id_parts(box)
    assert made == [((auto, "value"), (rows, "disabled"))]
    assert rows.disabled is True  # the initial state agrees with the link
    auto.value = False
    assert rows.disabled is True  # changed by the front-end alone


def test_drawing_sets_no_control(monkeypatch):
    """The figure and text follow the controls; drawing never writes back into a control."""
    box = widgets.identification_explorer(excitation="PRBS", fs=200, duration=2.0)
    _, rate, _, _, order, _, _, rows, text, _ = _id_parts(box)
    writes = []
    for w in (c for hbox in box.children[:3] for c in hbox.children):
        w.observe(lambda change, w=w: writes.append(w.description), names="value")
    # a view whose horizon the slider does not show: it is drawn, the slider is left alone
    monkeypatch.setattr(protocol, "suggest_horizon", lambda f_hz, dt: 30)
    order.value = 2
    assert writes == ["order"] and "horizon 30" in text.value and rows.value == 16
    monkeypatch.undo()
    rate.value = 500.0  # the automatic horizon follows the rate (a control, not the draw)
    assert sorted(writes[1:]) == ["fs (Hz)", "horizon (block rows)"] and rows.value == 39


def test_identification_explorer_refuses_a_horizon_below_the_order(id_box):
    *_, order, _, auto, rows, text, _ = _id_parts(id_box)
    auto.value = False
    order.value = 6
    rows.value = 2  # order must be < horizon: a message, not an exception
    assert "No result for these settings" in text.value and "fit" not in text.value
    rows.value = 30
    assert "fit" in text.value and "No result" not in text.value
    auto.value = True


def test_identification_explorer_reuses_the_records_when_only_the_model_changes(monkeypatch):
    calls = []
    real = views._records

    def counting(*args):
        calls.append(args)
        return real(*args)

    monkeypatch.setattr(views, "_records", counting)
    box = widgets.identification_explorer(excitation="PRBS", fs=200, duration=2.0)
    *_, order, _, auto, rows, text, _ = _id_parts(box)
    order.value = 2
    order.value = 6
    auto.value = False
    rows.value = 25
    assert len(calls) == 1 and "horizon 25" in text.value


def test_identification_explorer_refuses_a_rate_it_does_not_offer():
    with pytest.raises(ValueError, match="fs must be one of"):
        widgets.identification_explorer(fs=300.0)


# ------------------------------------------------------------------- static explorers
def _data(x):
    raw = re.search(r'<script type="application/json" class="cvib-data">(.*?)</script>', x.html)
    return json.loads(raw.group(1).replace("<\\/", "</"))


def test_lqg_static_explorer_frames_carry_the_views_numbers():
    qs, ws = [1e-8, 1e-2, 1.0], [1e4, 1e8]
    x = static_explorers.lqg_static_explorer(MODEL, q_values=qs, w_values=ws, q=1.0, w=1e8)
    assert x.n_frames == 12 and x.kind == "lqg"
    frames = _data(x)["frames"]
    assert set(frames) == {f"{i}|{j}|{k}" for i in range(3) for j in range(2) for k in range(2)}
    for key, frame in frames.items():
        i, j, k = (int(n) for n in key.split("|"))
        v = views.lqg_view(MODEL, qs[i], ws[j], ("current", "predictor")[k])
        assert frame["t"] == v.summary.split(" · ")
        hidden = frame["a"]["edge"]["visibility"] == "hidden"
        assert hidden == (v.band_hz is None)
    assert frames["0|0|0"]["t"][0] == "no suppression"
    # the page shows the initial frame (q = 1, w = 1e8, current) before any script runs
    assert 'value="2" aria-valuetext="1e+00"' in x.html
    first = views.lqg_view(MODEL, 1.0, 1e8).summary.split(" · ")[0]
    assert f"<div>{first.replace('<', '&lt;')}</div>" in x.html


def test_static_explorers_are_deterministic_self_contained_and_print():
    a = static_explorers.lqg_static_explorer(MODEL, q_values=[1.0], w_values=[1e4])
    b = static_explorers.lqg_static_explorer(MODEL, q_values=[1.0], w_values=[1e4])
    assert a.html == b.html
    assert "<form hidden" in a.html  # no dead control without JavaScript
    assert "@media print" in a.html
    assert not re.search(r'(src|href)="(https?:)?//', a.html)  # nothing fetched
    assert repr(a).startswith("<StaticExplorer lqg: 2 frames, ")


def test_identification_static_explorer_has_every_excitation_and_rate():
    x = static_explorers.identification_static_explorer(orders=[4], duration=2.0)
    assert x.n_frames == len(views.IDENTIFICATION_EXCITATIONS) * 3
    data = _data(x)
    assert data["labels"]["fs"] == ["1000 Hz", "500 Hz", "200 Hz"]
    assert sorted(data["x"]) == ["fs1000", "fs200", "fs500"]
    frame = data["frames"]["1|2|0"]  # PRBS at 200 Hz
    v = views.identification_view("PRBS", 200.0, duration=2.0)
    assert frame["t"][0] == v.summary
    assert any("higher fs" in line for line in frame["t"][1:])


def test_save_writes_a_standalone_page(tmp_path):
    x = static_explorers.lqg_static_explorer(MODEL, q_values=[1.0], w_values=[1e4])
    page = x.save(tmp_path / "lqg.html").read_text(encoding="utf-8")
    assert page.startswith("<!DOCTYPE html>") and x.html in page and 'charset="utf-8"' in page
