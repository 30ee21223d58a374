"""Shared docstring paragraphs, substituted at import time (as scipy's ``doccer`` does).

A docstring holds a placeholder line ``%(name)s`` (alone on its line, indented as the
paragraph should be); :func:`fill_doc` replaces it by the shared text, indented to match,
so :func:`help`, Sphinx and the docstring test all see the expanded text.

Examples
--------
>>> from cvib._docstrings import fill_doc
>>> @fill_doc(x="x : float\\n    A number, in m.")
... def f(x):
...     '''Double it.
...
...     Parameters
...     ----------
...     %(x)s
...     '''
...     return 2 * x
>>> print(f.__doc__.splitlines()[-2].strip())
A number, in m.
"""

from __future__ import annotations

import re
import textwrap
from collections.abc import Callable
from typing import TypeVar

__all__ = ["fill_doc"]

T = TypeVar("T", bound=Callable)

_PLACEHOLDER = re.compile(r"^(?P<indent>[ \t]*)%\((?P<name>\w+)\)s[ \t]*$", flags=re.MULTILINE)


def fill_doc(**texts: str) -> Callable[[T], T]:
    """Decorator: replace each placeholder line ``%(name)s`` of a docstring by ``texts[name]``.

    Parameters
    ----------
    **texts : str
        The shared paragraphs by name (dedented; the first line flush left).

    Returns
    -------
    callable
        A decorator that rewrites ``__doc__`` and returns the object unchanged otherwise.

    Raises
    ------
    KeyError
        At decoration (import) time, if a placeholder has no text.
    """

    def decorate(obj: T) -> T:
        def substitute(match: re.Match) -> str:
            text = textwrap.dedent(texts[match["name"]]).strip("\n")
            return textwrap.indent(text, match["indent"])

        if obj.__doc__:
            obj.__doc__ = _PLACEHOLDER.sub(substitute, obj.__doc__)
        return obj

    return decorate
