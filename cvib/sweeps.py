"""Parameter sweeps: a grid of settings × seeds, run in parallel, into a DataFrame.

:func:`sweep` calls one function for every (setting, seed) pair, through joblib: a process
backend on this machine (``"loky"``, so CPU-bound runs parallelise despite the GIL) or any
registered joblib backend, Dask's included (``backend="dask"`` sends the runs to the workers
of a ``dask.distributed.Client``, on this machine or on a cluster). A tqdm progress bar can be
switched off (``progress=False``, which notebooks checked by nbval need). Each run gets its
own ``numpy.random.Generator`` derived by :func:`run_seed` from the seed *and the setting's
content* (not its position in the list), so results do not change when settings are added,
removed or reordered, nor with the number of processes or the backend. Rows come back in a
stable order: settings as given, seeds as given within each setting.

The paper's identification protocol, the usual run function, is :mod:`cvib.book.protocol`.

Examples
--------
>>> import numpy as np
>>> from cvib.sweeps import grid, sweep
>>> def noisy_mean(n, rng):
...     return {"mean": float(rng.standard_normal(n).mean())}
>>> frame = sweep(noisy_mean, grid(n=[10, 1000]), seeds=[0, 1], progress=False)
>>> list(frame.columns)
['n', 'seed', 'mean', 'warnings']
>>> len(frame)
4
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import numbers
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats
from joblib import Parallel, delayed, parallel_config
from joblib import parallel as _joblib_parallel
from tqdm import tqdm

from ._validate import check_integer, check_positive, noun

__all__ = ["RateBound", "backends", "chains_needed", "grid", "rate_bound", "run_seed", "sweep"]

#: joblib backends that run on this machine: with ``n_jobs=1`` the sweep stays in-process.
_LOCAL_BACKENDS = ("loky", "multiprocessing", "threading", "sequential")

_DASK_CLIENT_HINT = (
    "start a Client before the sweep, on this machine:\n"
    "    from dask.distributed import Client\n"
    "    client = Client()  # a LocalCluster of worker processes\n"
    "or connected to a running scheduler:\n"
    '    client = Client("tcp://scheduler:8786")'
)


def backends() -> tuple[str, ...]:
    """The joblib backend names :func:`sweep` accepts (those registered with joblib).

    joblib's own (``"loky"``, ``"multiprocessing"``, ``"threading"``, ``"sequential"``),
    the external ones it knows how to register (``"dask"``), and any registered with
    :func:`joblib.register_parallel_backend`.

    Returns
    -------
    tuple of str
        Sorted backend names.

    Examples
    --------
    >>> {"loky", "threading", "sequential", "dask"} <= set(backends())
    True
    """
    names = set(_joblib_parallel.BACKENDS) | set(_joblib_parallel.EXTERNAL_BACKENDS)
    return tuple(sorted(names))


def _check_backend(backend: Any) -> str:
    """Validate ``backend`` and make sure joblib can build it (register Dask's, find a Client)."""
    if not isinstance(backend, str):
        raise TypeError(
            f"backend must be a joblib backend name, one of {backends()}, "
            f"got {type(backend).__name__}"
        )
    if backend not in backends():
        raise ValueError(
            f"backend must be one of the registered joblib backends {backends()}, got {backend!r}"
        )
    if backend == "dask":
        try:
            from distributed import get_client
        except ImportError as err:  # pragma: no cover - dask is in requirements.txt
            raise ImportError(
                'backend="dask" needs dask and distributed: pip install dask distributed'
            ) from err
        try:
            get_client()
        except ValueError as err:
            raise ValueError(
                f'backend="dask" needs a running dask.distributed Client: {_DASK_CLIENT_HINT}'
            ) from err
    if backend not in _joblib_parallel.BACKENDS:  # an external backend: register it once
        _joblib_parallel.EXTERNAL_BACKENDS[backend]()
    return backend


def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """Cartesian product of named axes, as a list of setting dicts (last axis fastest).

    Parameters
    ----------
    **axes : iterable
        ``name=values`` for each axis.

    Returns
    -------
    list of dict

    Examples
    --------
    >>> grid(signal=["noise", "prbs"], fs=[1000, 200])
    [{'signal': 'noise', 'fs': 1000}, {'signal': 'noise', 'fs': 200}, \
{'signal': 'prbs', 'fs': 1000}, {'signal': 'prbs', 'fs': 200}]
    """
    names = list(axes)
    values = []
    for name in names:
        vals = axes[name]
        if isinstance(vals, str) or not isinstance(vals, Iterable):
            raise TypeError(f"axis {name!r} must be an iterable of values, got {vals!r}")
        vals = list(vals)
        if not vals:
            raise ValueError(f"axis {name!r} must hold at least one value")
        values.append(vals)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values)]


def _canonical(setting: Mapping[str, Any]) -> str:
    def default(obj):
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        return repr(obj)

    return json.dumps(dict(setting), sort_keys=True, default=default)


def run_seed(setting: Mapping[str, Any], seed: int) -> np.random.SeedSequence:
    """The ``SeedSequence`` of one run: from ``seed`` and a hash of the setting's content.

    Parameters
    ----------
    setting : mapping
        The run's keyword arguments (JSON-serialisable values, or values with a stable
        ``repr``). Key order does not matter.
    seed : int
        Non-negative integer seed.

    Returns
    -------
    numpy.random.SeedSequence
        ``SeedSequence([seed, *words])`` where ``words`` are four 32-bit words of the
        SHA-256 of the setting's canonical JSON: equal settings and seeds give equal streams
        in any process; different settings give independent streams.

    Examples
    --------
    >>> import numpy as np
    >>> a = np.random.default_rng(run_seed({"fs": 200.0, "signal": "prbs"}, 3))
    >>> b = np.random.default_rng(run_seed({"signal": "prbs", "fs": 200.0}, 3))  # key order
    >>> c = np.random.default_rng(run_seed({"signal": "prbs", "fs": 500.0}, 3))
    >>> x, y, z = a.uniform(), b.uniform(), c.uniform()
    >>> x == y, x == z
    (True, False)
    """
    if not isinstance(setting, Mapping):
        raise TypeError(f"setting must be a mapping, got {type(setting).__name__}")
    seed = check_integer("seed", seed, minimum=0)
    digest = hashlib.sha256(_canonical(setting).encode("utf-8")).digest()
    words = [int.from_bytes(digest[i : i + 4], "little") for i in range(0, 16, 4)]
    return np.random.SeedSequence([seed, *words])


def _run_one(func, setting, seed, capture, seed_keys):
    keyed = setting if seed_keys is None else {k: setting.get(k) for k in seed_keys}
    rng = np.random.default_rng(run_seed(keyed, seed))
    if not capture:
        return func(**setting, rng=rng), ()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = func(**setting, rng=rng)
    messages = tuple(dict.fromkeys(f"{w.category.__name__}: {w.message}" for w in caught))
    return result, messages


def sweep(
    func: Callable[..., Mapping[str, Any] | Any],
    settings: Sequence[Mapping[str, Any]],
    seeds: Iterable[int] = (0,),
    *,
    n_jobs: int = 1,
    backend: str = "loky",
    progress: bool = True,
    description: str | None = None,
    capture_warnings: bool = True,
    seed_keys: Iterable[str] | None = None,
) -> pd.DataFrame:
    """Run ``func(**setting, rng=generator)`` for every setting and seed; collect a DataFrame.

    Parameters
    ----------
    func : callable
        Called as ``func(**setting, rng=numpy.random.Generator)``. Returns a mapping of
        result names to values (each becomes a column; scalars are best) or a single value
        (column ``value``). With a process backend it must be picklable (a module-level
        function, or one defined in a notebook: loky pickles those with cloudpickle).
    settings : sequence of mapping
        The runs' keyword arguments, e.g. from :func:`grid`; settings may have different
        keys (missing ones become NaN). They must not use the names ``rng`` or ``seed``.
    seeds : iterable of int, default (0,)
        Seeds; every setting is run once per seed.
    n_jobs : int, default 1
        Worker processes of a local backend (joblib convention: -1 uses every core); 1 runs
        in this process. Ignored by ``backend="dask"``, where the Client's workers (their
        threads) set how many runs go at once.
    backend : str, default "loky"
        A registered joblib backend (:func:`backends`): "loky" (processes) is the one for
        CPU-bound simulations on this machine; "dask" runs on the workers of the current
        ``dask.distributed.Client`` (start one first: ``client = Client()`` for a local
        cluster, ``Client("tcp://scheduler:8786")`` for a running scheduler). With a
        process or cluster backend, `func` and the settings travel by pickle.
    progress : bool, default True
        Show a tqdm progress bar on stderr. Pass False in notebooks that nbval checks.
    description : str, optional
        Label of the progress bar.
    capture_warnings : bool, default True
        Record the warnings each run raises (in the worker) into a ``warnings`` column of
        tuples of ``"Category: message"`` strings instead of letting them print from the
        worker processes at unpredictable times. False lets them propagate.
    seed_keys : iterable of str, optional
        The setting keys that enter each run's seed (default: all of them). Naming only the
        keys that describe the *experiment* (say ``signal`` and ``fs``) and not those of
        the *method* (say ``weighting``) gives common random numbers: two methods compared
        on the same seed see the very same data.

    Returns
    -------
    pandas.DataFrame
        One row per (setting, seed), settings in the given order and seeds within each; the
        setting's keys, ``seed``, the results and (if captured) ``warnings``.

    Raises
    ------
    ValueError
        If ``settings`` or ``seeds`` is empty, a setting uses a reserved key, a result
        name collides with a setting key, `backend` is not a registered joblib backend, or
        it is "dask" and no ``dask.distributed.Client`` is running.

    Notes
    -----
    Every run draws its randomness from ``numpy.random.default_rng(run_seed(setting,
    seed))`` (see :func:`run_seed`; only the ``seed_keys`` of the setting when given), so a
    sweep is reproducible whatever ``n_jobs``, the backend and the other settings in the list.

    Examples
    --------
    >>> def square(x, rng):
    ...     return {"x2": x * x, "u": round(float(rng.uniform()), 3)}
    >>> sweep(square, grid(x=[1, 2]), seeds=[7], progress=False, capture_warnings=False)
       x  seed  x2      u
    0  1     7   1  0.024
    1  2     7   4  0.516

    The same call runs on a Dask cluster once a Client is connected to its scheduler, and
    returns the same frame, row for row:

    >>> from dask.distributed import Client  # doctest: +SKIP
    >>> client = Client("tcp://scheduler:8786")  # Client(): a local cluster  # doctest: +SKIP
    >>> sweep(square, grid(x=[1, 2]), seeds=[7], progress=False, backend="dask")  # doctest: +SKIP
    """
    if not callable(func):
        raise TypeError(f"func must be callable, got {type(func).__name__}")
    settings = list(settings)
    if not settings:
        raise ValueError("settings must hold at least one setting, got none")
    for i, s in enumerate(settings):
        if not isinstance(s, Mapping):
            raise TypeError(f"settings[{i}] must be a mapping, got {type(s).__name__}")
        for key in ("rng", "seed"):
            if key in s:
                raise ValueError(f"settings[{i}] must not use the reserved key {key!r}")
    if isinstance(seeds, numbers.Integral):
        raise TypeError("seeds must be an iterable of integers, e.g. range(5), not an integer")
    seeds = [check_integer("seeds", s, minimum=0) for s in seeds]
    if not seeds:
        raise ValueError("seeds must hold at least one seed, got none")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    n_jobs = check_integer("n_jobs", n_jobs)
    if n_jobs == 0 or n_jobs < -1:
        raise ValueError(f"n_jobs must be a positive integer or -1, got {n_jobs}")
    backend = _check_backend(backend)
    if not isinstance(progress, bool):
        raise TypeError(f"progress must be a bool, got {type(progress).__name__}")

    if seed_keys is not None:
        if isinstance(seed_keys, str):
            raise TypeError("seed_keys must be an iterable of key names, not a string")
        seed_keys = tuple(seed_keys)
    tasks = [(dict(s), seed) for s in settings for seed in seeds]
    calls = (delayed(_run_one)(func, s, seed, capture_warnings, seed_keys) for s, seed in tasks)
    local = backend in _LOCAL_BACKENDS
    in_process = backend == "sequential" or (local and n_jobs == 1)
    # parallel_config builds the backend as joblib means it to be built (Dask's must not get
    # Parallel's own keywords); a cluster backend sizes itself from its workers (n_jobs=-1).
    config = (
        contextlib.nullcontext()
        if in_process
        else parallel_config(backend=backend, n_jobs=n_jobs if local else -1)
    )
    rows = []
    with config:
        if in_process:
            outputs = (_run_one(func, s, seed, capture_warnings, seed_keys) for s, seed in tasks)
        else:
            outputs = Parallel(return_as="generator")(calls)
        bar = tqdm(outputs, total=len(tasks), desc=description, disable=not progress)
        for (setting, seed), (result, caught) in zip(tasks, bar, strict=True):
            if not isinstance(result, Mapping):
                result = {"value": result}
            clash = set(result) & (set(setting) | {"seed", "warnings"})
            if clash:
                raise ValueError(
                    f"func returned result {noun(len(clash), 'name')} {sorted(clash)} that "
                    f"{'collides' if len(clash) == 1 else 'collide'} with setting "
                    "keys or the reserved 'seed'/'warnings' columns"
                )
            row = {**setting, "seed": seed, **result}
            if capture_warnings:
                row["warnings"] = caught
            rows.append(row)
    return pd.DataFrame(rows)


# ------------------------------------------------------------------------------ rates, bounds
@dataclass(frozen=True)
class RateBound:
    """An observed rate ``k of n`` with its one-sided Clopper–Pearson upper bound.

    Attributes
    ----------
    k, n : int
        Events (e.g. unstable loops) and trials (chains).
    confidence : float
        Confidence level of the bound (e.g. 0.95).
    fraction : float
        ``k / n``.
    upper : float
        One-sided upper bound: the largest rate ``p`` for which seeing at most ``k`` events
        in ``n`` trials still has probability ``>= 1 - confidence``
        (``scipy.stats.beta.ppf(confidence, k + 1, n - k)``, 1 when ``k = n``).
    """

    k: int
    n: int
    confidence: float
    fraction: float
    upper: float

    def __str__(self) -> str:
        return (
            f"{self.k} of {self.n} (one-sided {100 * self.confidence:g} % upper bound "
            f"{self.upper_percent})"
        )

    @property
    def upper_percent(self) -> str:
        """:attr:`upper` as a percentage, rounded up (one decimal from 1 %, two significant
        digits below), e.g. ``"3.0 %"``: a bound is never shown smaller than it is."""
        return _percent(self.upper)

    def at_most(self, rate: float) -> bool:
        """The verdict "the rate is at most `rate`" at this confidence: ``upper <= rate``.

        Parameters
        ----------
        rate : float
            The claimed largest rate, e.g. 0.01 for "≤ 1 %".

        Returns
        -------
        bool

        Examples
        --------
        >>> from cvib.sweeps import rate_bound
        >>> rate_bound(0, 100).at_most(0.01), rate_bound(0, 100).at_most(0.05)
        (False, True)
        """
        return bool(self.upper <= rate)


def _percent(p: float) -> str:
    """A bound as a percentage, rounded *up* (a bound is never shown smaller than it is):
    one decimal from 1 %, two significant digits below."""
    pct = 100.0 * p
    digits = 1 if pct >= 1.0 else max(1, 1 - int(np.floor(np.log10(max(pct, 1e-12)))))
    shown = np.ceil(pct * 10.0**digits - 1e-6) / 10.0**digits
    return f"{shown:.{digits}f} %"


def rate_bound(k: int, n: int, *, confidence: float = 0.95) -> RateBound:
    """The rate ``k of n`` with its one-sided Clopper–Pearson (exact binomial) upper bound.

    "0 of 100 chains unstable" does not mean "at most 1 %": a true rate of 3 % gives 0 of
    100 with probability 0.048. The bound is the rate above which the observation would be
    rarer than ``1 - confidence``; a verdict "at most r" needs ``upper <= r``
    (:meth:`RateBound.at_most`), which for ``k = 0`` takes ``n >= log(1 - confidence) /
    log(1 - r)`` trials (:func:`chains_needed`: 299 for 1 % at 95 %).

    Parameters
    ----------
    k : int
        Number of events, ``0 <= k <= n``.
    n : int
        Number of trials, >= 1.
    confidence : float, default 0.95
        One-sided confidence level, in (0, 1).

    Returns
    -------
    RateBound

    Raises
    ------
    ValueError
        Counts that are not integers, ``n < 1``, ``k`` outside ``[0, n]`` or a confidence
        outside (0, 1).

    Examples
    --------
    >>> from cvib.sweeps import rate_bound
    >>> print(rate_bound(0, 100))
    0 of 100 (one-sided 95 % upper bound 3.0 %)
    >>> rate_bound(0, 299).at_most(0.01), rate_bound(0, 298).at_most(0.01)
    (True, False)
    """
    n = check_integer("n", n, minimum=1)
    k = check_integer("k", k, minimum=0)
    if k > n:
        raise ValueError(f"k must be at most n = {n} (events among the trials), got {k}")
    confidence = check_positive("confidence", confidence)
    if not confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    upper = 1.0 if k == n else float(scipy.stats.beta.ppf(confidence, k + 1, n - k))
    return RateBound(k=k, n=n, confidence=float(confidence), fraction=k / n, upper=upper)


def chains_needed(rate: float, *, confidence: float = 0.95) -> int:
    """Trials with no event needed for the verdict "at most `rate`" at `confidence`.

    The smallest ``n`` with ``(1 - rate)^n <= 1 - confidence``, i.e. the ``n`` for which
    :func:`rate_bound` ``(0, n)`` has ``upper <= rate``.

    Parameters
    ----------
    rate : float
        The rate to bound, in (0, 1) (0.01 for "≤ 1 %").
    confidence : float, default 0.95
        One-sided confidence level, in (0, 1).

    Returns
    -------
    int
        Trials needed, all without the event.

    Examples
    --------
    >>> from cvib.sweeps import chains_needed
    >>> chains_needed(0.01), chains_needed(0.05)
    (299, 59)
    """
    rate = check_positive("rate", rate)
    confidence = check_positive("confidence", confidence)
    if not (rate < 1.0 and confidence < 1.0):
        raise ValueError(f"rate and confidence must be in (0, 1), got {rate!r}, {confidence!r}")
    n = int(np.ceil(np.log1p(-confidence) / np.log1p(-rate) - 1e-9))
    while rate_bound(0, n, confidence=confidence).upper > rate:
        n += 1
    return n
