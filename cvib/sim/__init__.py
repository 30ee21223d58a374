"""The virtual rig: the paper's piezo cantilever and the simulated experiment on it.

- :mod:`cvib.sim.beam`: :class:`~cvib.sim.beam.CantileverBeam` and
  :class:`~cvib.sim.beam.PiezoPatch`, a modal Euler–Bernoulli model with piezo actuation;
- :mod:`cvib.sim.rig`: one :class:`~cvib.sim.rig.Rig` (DAQ rate, amplifier, beam, laser
  sensor, noise), whose :meth:`~cvib.sim.rig.Rig.run` is the experiment (a
  :class:`~cvib.sim.rig.Record`) and :meth:`~cvib.sim.rig.Rig.plant` the exact sampled model
  of that chain.

The simulator takes the paper's values as its defaults (named constants, each saying where
it comes from or that it is an assumption); it reads no file and imports nothing from
:mod:`cvib.book`.

Examples
--------
>>> from cvib.sim import CantileverBeam
>>> round(float(CantileverBeam().natural_frequencies(1)[0]), 1)
32.8
"""

from . import beam, rig
from .beam import CantileverBeam, PiezoPatch
from .rig import Record, Rig

__all__ = ["CantileverBeam", "PiezoPatch", "Record", "Rig", "beam", "rig"]
