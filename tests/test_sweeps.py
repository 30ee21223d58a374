"""cvib.sweeps: grids, per-run seeding and the parallel sweep."""

import warnings

import numpy as np
import pandas as pd
import pytest
import scipy.stats

from cvib.sweeps import grid, run_seed, sweep


def draw(n, rng, scale=1.0):
    """Module-level (picklable) run function: a few draws and their mean."""
    x = scale * rng.standard_normal(n)
    return {"first": float(x[0]), "mean": float(x.mean())}


def warn_once(n, rng):
    warnings.warn(f"n is {n}", RuntimeWarning, stacklevel=1)
    warnings.warn(f"n is {n}", RuntimeWarning, stacklevel=1)  # duplicates collapse
    return n * 2


def test_grid_is_the_cartesian_product_last_axis_fastest():
    g = grid(a=[1, 2], b=["x", "y", "z"])
    assert len(g) == 6
    assert g[0] == {"a": 1, "b": "x"} and g[1] == {"a": 1, "b": "y"}
    assert g[-1] == {"a": 2, "b": "z"}


@pytest.mark.parametrize(
    ("axes", "error", "match"),
    [
        ({"a": []}, ValueError, "^axis 'a' must hold at least one value"),
        ({"a": "abc"}, TypeError, "^axis 'a' must be an iterable of values, got 'abc'"),
    ],
)
def test_grid_rejects_bad_axes(axes, error, match):
    with pytest.raises(error, match=match):
        grid(**axes)


def test_run_seed_depends_on_content_not_key_order():
    a = run_seed({"x": 1, "y": 2.5}, 3).generate_state(4)
    b = run_seed({"y": 2.5, "x": 1}, 3).generate_state(4)
    np.testing.assert_array_equal(a, b)
    c = run_seed({"x": 1, "y": 2.5}, 4).generate_state(4)
    d = run_seed({"x": 2, "y": 2.5}, 3).generate_state(4)
    assert not np.array_equal(a, c) and not np.array_equal(a, d)


def test_run_seed_rejects_negative_seed():
    with pytest.raises(ValueError, match=r"^seed must be >= 0, got -1"):
        run_seed({"x": 1}, -1)


def test_sweep_rows_in_stable_order_with_expected_values():
    settings = grid(n=[5, 50])
    frame = sweep(draw, settings, seeds=[2, 0], progress=False)
    assert list(frame["n"]) == [5, 5, 50, 50]
    assert list(frame["seed"]) == [2, 0, 2, 0]
    # Each row equals a direct call with the documented generator.
    for _, row in frame.iterrows():
        rng = np.random.default_rng(run_seed({"n": row["n"]}, row["seed"]))
        assert row["mean"] == draw(row["n"], rng)["mean"]


def test_sweep_result_does_not_depend_on_other_settings_or_order():
    one = sweep(draw, [{"n": 50}], seeds=[1], progress=False)
    many = sweep(draw, [{"n": 5}, {"n": 7}, {"n": 50}], seeds=[1], progress=False)
    assert many.loc[2, "mean"] == one.loc[0, "mean"]


def test_sweep_in_processes_equals_sequential():
    settings = [{"n": 10}, {"n": 20, "scale": 3.0}, {"n": 30}]
    seq = sweep(draw, settings, seeds=range(3), progress=False)
    par = sweep(draw, settings, seeds=range(3), n_jobs=2, progress=False)
    pd.testing.assert_frame_equal(seq, par)
    assert np.isnan(seq.loc[0, "scale"]) and seq.loc[3, "scale"] == 3.0


def test_sweep_scalar_result_and_captured_warnings():
    frame = sweep(warn_once, grid(n=[1, 2]), progress=False)
    assert list(frame["value"]) == [2, 4]
    assert frame.loc[1, "warnings"] == ("RuntimeWarning: n is 2",)


def test_sweep_lets_warnings_through_on_request():
    with pytest.warns(RuntimeWarning, match="n is 1"):
        sweep(warn_once, [{"n": 1}], progress=False, capture_warnings=False)


def test_sweep_progress_bar_goes_to_stderr(capsys):
    sweep(draw, grid(n=[3, 4]), progress=True, description="demo")
    err = capsys.readouterr().err
    assert "demo" in err and "2/2" in err
    sweep(draw, grid(n=[3, 4]), progress=False, description="quiet")
    assert "quiet" not in capsys.readouterr().err


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"settings": []}, ValueError, r"^settings must hold at least one setting, got none"),
        (
            {"settings": [{"n": 1, "rng": 0}]},
            ValueError,
            r"^settings\[0\] must not use the reserved key 'rng'",
        ),
        ({"settings": [3]}, TypeError, r"^settings\[0\] must be a mapping, got int"),
        ({"seeds": []}, ValueError, r"^seeds must hold at least one seed, got none"),
        ({"seeds": 5}, TypeError, r"^seeds must be an iterable of integers, e.g. range\(5\)"),
        ({"seeds": [1, 1]}, ValueError, r"^seeds must be distinct, got \[1, 1\]"),
        ({"n_jobs": 0}, ValueError, r"^n_jobs must be a positive integer or -1, got 0"),
        ({"backend": "spark"}, ValueError, r"backend must be one of .*'loky'.*got 'spark'"),
        ({"backend": 3}, TypeError, "backend must be a joblib backend name"),
        ({"progress": 1}, TypeError, r"^progress must be a bool, got int"),
    ],
)
def test_sweep_validates_arguments(kwargs, error, match):
    args = {"settings": [{"n": 3}], "seeds": [0], "progress": False}
    args.update(kwargs)
    with pytest.raises(error, match=match):
        sweep(draw, **args)


def test_sweep_rejects_result_name_clash():
    def clash(n, rng):
        return {"n": n}

    with pytest.raises(ValueError, match=r"result name \['n'\] that collides with setting"):
        sweep(clash, [{"n": 1}], progress=False)


def test_sweep_seed_keys_give_common_random_numbers():
    settings = [{"n": 20, "scale": 1.0}, {"n": 20, "scale": 2.0}]
    frame = sweep(draw, settings, seeds=[0], progress=False, seed_keys=["n"])
    assert frame.loc[1, "mean"] == pytest.approx(2.0 * frame.loc[0, "mean"])
    apart = sweep(draw, settings, seeds=[0], progress=False)
    assert apart.loc[1, "mean"] != pytest.approx(2.0 * apart.loc[0, "mean"])
    with pytest.raises(TypeError, match=r"^seed_keys must be an iterable of key names, not a"):
        sweep(draw, settings, progress=False, seed_keys="n")


def test_backends_lists_the_registered_joblib_backends():
    from joblib.parallel import BACKENDS

    from cvib.sweeps import backends

    names = backends()
    assert set(BACKENDS) <= set(names) and "dask" in names
    assert list(names) == sorted(names)


def test_sweep_on_threads_equals_sequential():
    settings = [{"n": 10}, {"n": 20}]
    seq = sweep(draw, settings, seeds=range(2), progress=False)
    thr = sweep(draw, settings, seeds=range(2), n_jobs=2, backend="threading", progress=False)
    pd.testing.assert_frame_equal(seq, thr)


def test_sweeps_holds_only_the_generic_machinery():
    """cvib.sweeps knows nothing of beams, models or the book: from cvib it imports only the
    argument checks (lazy imports included), and each of its public names is its own."""
    import ast
    import inspect

    import cvib.sweeps

    tree = ast.parse(inspect.getsource(cvib.sweeps))
    from_cvib = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level > 0 or (node.module or "").split(".")[0] == "cvib":
                from_cvib.add(node.module)
        elif isinstance(node, ast.Import):
            from_cvib |= {a.name for a in node.names if a.name.split(".")[0] == "cvib"}
    assert from_cvib == {"_validate"}
    for name in cvib.sweeps.__all__:
        assert getattr(cvib.sweeps, name).__module__ == "cvib.sweeps", name


# ------------------------------------------------------------------- rate bounds
@pytest.mark.parametrize(("k", "n"), [(0, 1), (0, 100), (0, 299), (3, 1000), (117, 121), (5, 5)])
def test_rate_bound_is_the_exact_binomial_bound(k, n):
    from cvib.sweeps import rate_bound

    b = rate_bound(k, n)
    assert b.fraction == k / n
    if k == n:
        assert b.upper == 1.0
    else:  # P(X <= k | upper) = 1 - confidence: the defining equation, by scipy's binomial
        assert scipy.stats.binom.cdf(k, n, b.upper) == pytest.approx(0.05, rel=1e-8)
        assert b.upper > b.fraction


def test_rate_bound_text_rounds_up_and_verdict_needs_299():
    from cvib.sweeps import chains_needed, rate_bound

    assert str(rate_bound(0, 100)) == "0 of 100 (one-sided 95 % upper bound 3.0 %)"
    assert "0.78 %" in str(rate_bound(3, 1000))  # 0.7739... shown rounded up
    assert chains_needed(0.01) == 299
    assert rate_bound(0, 299).at_most(0.01) and not rate_bound(0, 298).at_most(0.01)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"k": 3, "n": 2}, "k must be at most n"),
        ({"k": 0, "n": 0}, "n must be"),
        ({"k": -1, "n": 4}, "k must be"),
        ({"k": 0, "n": 4, "confidence": 1.0}, "confidence"),
    ],
)
def test_rate_bound_rejects_bad_counts(kwargs, match):
    from cvib.sweeps import rate_bound

    with pytest.raises(ValueError, match=match):
        rate_bound(**kwargs)
