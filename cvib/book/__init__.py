"""The book's own code: what only the replication of the paper needs.

The paper's published numbers (:mod:`cvib.book.paper`, with its data shipped as package
data and read on demand), its identification protocol (:mod:`cvib.book.protocol`), the
"beyond the paper" studies (:mod:`cvib.book.studies`), verdict rules and captioned tables
(:mod:`cvib.book.report`), the figures and drawings (:mod:`cvib.book.plots`,
:mod:`cvib.book.diagrams`) and the explorers (:mod:`cvib.book.views`,
:mod:`cvib.book.widgets`, :mod:`cvib.book.static_explorers`). Nothing in :mod:`cvib` or
:mod:`cvib.sim` imports from here.

Examples
--------
>>> from cvib.book import paper
>>> paper.claims()["first_natural_frequency"]
32.8
"""

from . import paper

__all__ = ["paper"]
