"""IdentifiedModel persists: pickle, deepcopy, and the .npz of save / cvib.load_model."""

from __future__ import annotations

import copy
import dataclasses
import pickle
import zipfile

import control
import numpy as np
import pytest

import cvib
from cvib.subspace import _model


@pytest.fixture(scope="module")
def record():
    """Two inputs, three outputs, two lightly damped modes, a little output noise."""
    rng = np.random.default_rng(31)
    A = np.array([[0.95, 0.3, 0, 0], [-0.3, 0.95, 0, 0], [0, 0, 0.8, 0.5], [0, 0, -0.5, 0.8]])
    plant = control.ss(A, rng.standard_normal((4, 2)), rng.standard_normal((3, 4)), 0, 0.001)
    u = rng.standard_normal((6000, 2))
    y = control.forced_response(plant, U=u.T).outputs.T
    return u, y + 0.01 * rng.standard_normal(y.shape)


@pytest.fixture(scope="module")
def fit(record):
    u, y = record
    return cvib.n4sid(u, y, dt=0.001)  # defaults: an order-selection table comes with it


def _same_model(a, b, u, y):
    """Every field, the repr, the simulation and the prediction, to the bit."""
    for f in dataclasses.fields(a):
        if f.name in ("model", "order_selection"):
            continue
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and np.array_equal(va, vb), f.name
        else:
            assert type(va) is type(vb) and va == vb, f.name
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(a.model, m), getattr(b.model, m))
    assert a.dt == b.dt and a.model.dt == b.model.dt
    assert a.model.input_labels == b.model.input_labels
    assert a.model.output_labels == b.model.output_labels
    assert a.model.state_labels == b.model.state_labels
    assert repr(a) == repr(b)
    np.testing.assert_array_equal(a.simulate(u), b.simulate(u))
    np.testing.assert_array_equal(a.simulate(u, y), b.simulate(u, y))
    np.testing.assert_array_equal(a.predict(u, y, steps=3), b.predict(u, y, steps=3))
    if a.order_selection is None:
        assert b.order_selection is None
    else:
        assert a.order_selection.equals(b.order_selection)
        assert list(a.order_selection.dtypes) == list(b.order_selection.dtypes)
        assert a.order_selection.attrs == b.order_selection.attrs


def test_a_model_pickles_and_deep_copies(fit, record):
    assert fit.order_selection is not None and fit.model.noutputs == 3
    back = pickle.loads(pickle.dumps(fit))
    _same_model(fit, back, *record)
    _same_model(fit, copy.deepcopy(fit), *record)


def test_save_and_load_model_give_the_same_model(fit, record, tmp_path):
    path = fit.save(tmp_path / "plate")
    assert path == tmp_path / "plate.npz" and path.is_file()
    back = cvib.load_model(path)
    _same_model(fit, back, *record)
    # a plain .npz: no pickled objects, every key of the documented layout
    with np.load(path, allow_pickle=False) as data:
        assert int(data["format_version"]) == _model.FORMAT_VERSION == 1
        assert str(data["kind"]) == "cvib.IdentifiedModel"
        for key in ("A", "B", "C", "D", "dt", "L", "QN", "RN", "NN", "noise_covariance"):
            assert data[key].dtype == np.float64, key
    # a path given with its suffix is used as it is, and str works as well as a Path
    assert fit.save(str(tmp_path / "again.npz")) == tmp_path / "again.npz"
    # a fit without a table (explicit order and feedthrough)
    u, y = record
    plain = cvib.n4sid(u, y, 4, dt=0.001, feedthrough=False)
    assert plain.order_selection is None
    _same_model(plain, cvib.load_model(plain.save(tmp_path / "plain")), u, y)


def test_load_model_refuses_other_versions_and_other_files(fit, tmp_path):
    path = fit.save(tmp_path / "m.npz")
    with np.load(path) as data:
        content = dict(data)
    content["format_version"] = np.int64(2)
    np.savez(tmp_path / "future.npz", **content)
    with pytest.raises(ValueError, match="format_version 2; this cvib reads format_version 1"):
        cvib.load_model(tmp_path / "future.npz")
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    with pytest.raises(ValueError, match="is not a saved cvib model"):
        cvib.load_model(tmp_path / "other.npz")
    (tmp_path / "text.npz").write_text("not a zip")
    with pytest.raises(ValueError, match="is not a saved cvib model"):
        cvib.load_model(tmp_path / "text.npz")
    with pytest.raises(FileNotFoundError):
        cvib.load_model(tmp_path / "missing.npz")
    del content["RN"]
    np.savez(tmp_path / "cut.npz", **content | {"format_version": np.int64(1)})
    with pytest.raises(ValueError, match=r"incomplete cvib model file: no \['RN'\]"):
        cvib.load_model(tmp_path / "cut.npz")
    assert zipfile.is_zipfile(path)


def test_a_record_that_does_not_fit_the_model_names_both_shapes(fit, record):
    u, y = record
    with pytest.raises(
        ValueError,
        match=r"^u must have 2 channels like the model's inputs "
        r"\(B of shape \(\d+, 2\)\), got shape \(6000, 3\)",
    ):
        fit.simulate(np.zeros((6000, 3)))
    with pytest.raises(
        ValueError,
        match=r"^y must have 3 channels like the model's outputs "
        r"\(C of shape \(3, \d+\)\), got shape \(6000, 2\)",
    ):
        fit.predict(u, y[:, :2])
    with pytest.raises(
        ValueError,
        match=r"^y must have 6000 samples like u \(shape "
        r"\(6000, 2\)\), got shape \(5999, 3\)",
    ):
        fit.simulate(u, y[:-1])
