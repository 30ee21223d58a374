"""cvib: subspace identification and LQG vibration control of lightly damped structures.

The package has three layers, and imports point down the list, never up:

- ``cvib`` (this package), the core a user with measured data calls: measured records
  (:func:`load_record`, :class:`Record`, :mod:`~cvib.records`), excitation
  :mod:`~cvib.signals`, subspace identification (:func:`n4sid`, :mod:`~cvib.subspace`;
  a model saved with :meth:`IdentifiedModel.save` reads back with :func:`load_model`), the
  stabilization diagram (``cvib.stabilization(u, y, ...)``, :class:`Stabilization`,
  :func:`stabilization_diagram`, :mod:`~cvib.stabilization`),
  goodness of fit (:mod:`~cvib.metrics`), model analysis (:func:`h1_estimate`,
  :func:`modal_table`, :mod:`~cvib.analysis`), the residual test of a model
  (:func:`residual_test`, :mod:`~cvib.validation`), LQG design (:func:`design`,
  :mod:`~cvib.lqg`), loop analysis (:func:`sensitivity`, :func:`margins`,
  :mod:`~cvib.loop`), weights from a command budget (:func:`design_for_budget`,
  :mod:`~cvib.budgets`), robust stability certificates (:func:`nu_gap`,
  :func:`stability_margin`, :mod:`~cvib.certificate`), the controller for a real-time target
  (:func:`export_controller`, :mod:`~cvib.export`) and seeded parameter sweeps
  (:mod:`~cvib.sweeps`);
- :mod:`cvib.sim`, the virtual rig: the piezo cantilever and the simulated experiment;
- :mod:`cvib.book`, the book's own code: the paper's numbers, its protocol, the studies,
  verdicts, figures and explorers.

Examples
--------
>>> import numpy as np
>>> from cvib import design, n4sid
>>> rng = np.random.default_rng(0)
>>> u = rng.standard_normal(2000)
>>> y = np.zeros_like(u)
>>> for k in range(1, len(u)):  # a first-order plant, pole at z = 0.9
...     y[k] = 0.9 * y[k - 1] + 0.5 * u[k - 1]
>>> y += 0.01 * rng.standard_normal(len(u))
>>> fit = n4sid(u, y, 1, dt=0.01, horizon=5, feedthrough=False)
>>> round(float(fit.model.A[0, 0]), 3)
0.9
>>> ctrl = design(fit.model, 1.0, 1.0, noise=fit)  # Q = 1, R = 1, W and V from the fit
>>> ctrl.controller.nstates
1
"""

from . import (
    analysis,
    budgets,
    certificate,
    datasets,
    export,
    loop,
    lqg,
    metrics,
    records,
    signals,
    stabilization,
    subspace,
    sweeps,
    validation,
)
from .analysis import h1_estimate, modal_table
from .budgets import BudgetDesign, design_for_budget
from .certificate import nu_gap, stability_margin
from .export import export_controller
from .loop import margins, sensitivity
from .lqg import LQGDesign, design
from .records import Record, load_record
from .stabilization import Stabilization, stabilization_diagram
from .subspace import IdentifiedModel, load_model, n4sid
from .validation import ResidualTest, residual_test

__version__ = "0.1.0"
__all__ = [
    "BudgetDesign",
    "IdentifiedModel",
    "LQGDesign",
    "Record",
    "ResidualTest",
    "Stabilization",
    "__version__",
    "analysis",
    "budgets",
    "certificate",
    "datasets",
    "design",
    "design_for_budget",
    "export",
    "export_controller",
    "h1_estimate",
    "load_model",
    "load_record",
    "loop",
    "lqg",
    "margins",
    "metrics",
    "modal_table",
    "n4sid",
    "nu_gap",
    "records",
    "residual_test",
    "sensitivity",
    "signals",
    "stability_margin",
    "stabilization",
    "stabilization_diagram",
    "subspace",
    "sweeps",
    "validation",
]
