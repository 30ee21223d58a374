"""Argument checking shared by every public function of :mod:`cvib`.

Each helper raises :class:`TypeError` or :class:`ValueError` with the argument's name, what
was expected and what was found, and returns the cleaned value, so a public function reads::

    fs = check_positive("fs", fs)
    u = check_signal("u", u)
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = [
    "check_array",
    "check_choice",
    "check_in_range",
    "check_integer",
    "check_positive",
    "check_real",
    "check_rng",
    "check_signal",
    "check_square",
    "check_symmetric_psd",
    "counted",
    "noun",
    "renamed",
]


def check_real(name: str, value: Any, *, allow_inf: bool = False) -> float:
    """Return ``value`` as a float; reject non-numbers, booleans, NaN and (by default) inf."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
    value = float(value)
    if np.isnan(value) or (np.isinf(value) and not allow_inf):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def check_positive(name: str, value: Any, *, strict: bool = True) -> float:
    """Return ``value`` as a float that is > 0 (``strict``) or >= 0."""
    value = check_real(name, value)
    if (strict and value <= 0) or (not strict and value < 0):
        bound = "> 0" if strict else ">= 0"
        raise ValueError(f"{name} must be {bound}, got {value:g}")
    return value


def check_in_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> float:
    """Return ``value`` as a float inside ``[low, high]`` (ends open on request)."""
    value = check_real(name, value)
    too_low = value <= low if low_open else value < low
    too_high = value >= high if high_open else value > high
    if too_low or too_high:
        left = "(" if low_open else "["
        right = ")" if high_open else "]"
        raise ValueError(f"{name} must lie in {left}{low:g}, {high:g}{right}, got {value:g}")
    return value


def check_integer(name: str, value: Any, *, minimum: int | None = None) -> int:
    """Return ``value`` as an ``int`` (NumPy integers accepted, floats and bools rejected)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an integer, got {type(value).__name__}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def check_rng(name: str, value: Any, *, allow_none: bool = False) -> np.random.Generator:
    """Return a ``numpy.random.Generator`` from a Generator or a non-negative int seed.

    ``None`` (fresh entropy from the operating system) only when ``allow_none``.
    """
    if isinstance(value, np.random.Generator):
        return value
    if value is None and allow_none:
        return np.random.default_rng()
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        expected = "a numpy.random.Generator or an int seed" + (" or None" if allow_none else "")
        raise TypeError(f"{name} must be {expected}, got {type(value).__name__}")
    if value < 0:
        raise ValueError(f"{name} must be a non-negative int seed, got {value}")
    return np.random.default_rng(int(value))


def check_choice(name: str, value: Any, choices: Iterable[str]) -> str:
    """Return ``value`` if it is one of ``choices`` (strings, compared case-insensitively)."""
    choices = tuple(choices)
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, one of {choices}, got {type(value).__name__}")
    lowered = value.lower()
    if lowered not in choices:
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return lowered


def check_array(
    name: str,
    value: Any,
    *,
    ndim: int | tuple[int, ...] | None = None,
    shape: tuple[int | None, ...] | None = None,
    min_length: int | None = None,
) -> np.ndarray:
    """Return ``value`` as a finite float array, checking dimensions and shape.

    ``shape`` may hold ``None`` for a free axis. ``min_length`` bounds the first axis.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise TypeError(
            f"{name} must be array-like of real numbers, got {type(value).__name__}"
        ) from None
    if ndim is not None:
        allowed = (ndim,) if isinstance(ndim, int) else tuple(ndim)
        if arr.ndim not in allowed:
            raise ValueError(
                f"{name} must have {_or(allowed)} {noun(max(allowed), 'dimension')}, "
                f"got shape {arr.shape}"
            )
    if shape is not None:
        if arr.ndim != len(shape) or any(
            want is not None and want != got for want, got in zip(shape, arr.shape, strict=True)
        ):
            want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if min_length is not None and (arr.ndim == 0 or arr.shape[0] < min_length):
        found = 0 if arr.ndim == 0 else arr.shape[0]
        raise ValueError(f"{name} must have at least {min_length} samples, got {found}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} must be finite: it holds {counted(bad, 'NaN or inf value')}")
    return arr


def check_signal(name: str, value: Any, *, min_length: int = 1) -> np.ndarray:
    """Return a sampled signal as a finite 1-D float array of at least ``min_length``."""
    return check_array(name, value, ndim=1, min_length=min_length)


def check_square(name: str, value: Any, size: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite square matrix (scalars become 1×1), of ``size`` if given."""
    arr = np.atleast_2d(check_array(name, value, ndim=(0, 1, 2)))
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"{name} must be a square matrix, got shape {arr.shape}")
    if size is not None and arr.shape[0] != size:
        raise ValueError(f"{name} must have shape ({size}, {size}), got {arr.shape}")
    return arr


def check_symmetric_psd(
    name: str, value: Any, size: int | None = None, *, definite: bool = False
) -> np.ndarray:
    """Return a symmetric positive semi-definite (or ``definite``) matrix, else raise."""
    arr = check_square(name, value, size)
    # relative to the matrix's own size: a weight of 1e-13 (R for a budget of hundreds of
    # volts) is as definite as one of 1
    scale = float(np.max(np.abs(arr))) if arr.size else 0.0
    if not np.allclose(arr, arr.T, rtol=1e-10, atol=1e-12 * scale):
        raise ValueError(f"{name} must be symmetric")
    eig_min = float(np.min(np.linalg.eigvalsh((arr + arr.T) / 2)))
    if definite and eig_min <= 1e-12 * scale:
        raise ValueError(f"{name} must be positive definite, smallest eigenvalue is {eig_min:.3g}")
    if not definite and eig_min < -1e-10 * scale:
        raise ValueError(
            f"{name} must be positive semi-definite, smallest eigenvalue is {eig_min:.3g}"
        )
    return (arr + arr.T) / 2


def _or(options: tuple[int, ...]) -> str:
    return " or ".join(str(o) for o in options)


def noun(count: int, singular: str, plural: str | None = None) -> str:
    """The noun for ``count`` things: ``noun(1, "state")`` is "state", else "states".

    >>> noun(1, "column"), noun(3, "column"), noun(2, "matrix", "matrices")
    ('column', 'columns', 'matrices')
    """
    return singular if count == 1 else (plural or singular + "s")


def counted(count: int, singular: str, plural: str | None = None) -> str:
    """``count`` and its noun, as prose writes them: "1 state", "10 states", "0 states".

    >>> counted(1, "state"), counted(10, "state"), counted(0, "input")
    ('1 state', '10 states', '0 inputs')
    """
    return f"{count} {noun(count, singular, plural)}"


def renamed(old: str, new: str, note: str = "") -> property:
    """A read-only property ``old`` that warns (``DeprecationWarning``) and reads ``new``.

    For a public attribute given a new name: ``K = renamed("K", "L")`` in a class body.

    >>> class Fit:
    ...     L = 2.0
    ...     K = renamed("K", "L")
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as seen:
    ...     warnings.simplefilter("always")
    ...     Fit().K, str(seen[0].message)
    (2.0, 'Fit.K is now Fit.L')
    """

    def get(self: Any) -> Any:
        owner = type(self).__name__
        warnings.warn(
            f"{owner}.{old} is now {owner}.{new}{note}", DeprecationWarning, stacklevel=2
        )
        return getattr(self, new)

    return property(get, doc=f"Deprecated name of :attr:`{new}`.")
