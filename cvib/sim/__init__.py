"""The virtual rig: the paper's piezo cantilever and the simulated experiment on it.

- :mod:`cvib.sim.beam`: :class:`~cvib.sim.beam.CantileverBeam` and
  :class:`~cvib.sim.beam.PiezoPatch`, a modal Euler–Bernoulli model with piezo actuation;
- :mod:`cvib.sim.rig`: one :class:`~cvib.sim.rig.Rig` (DAQ rate, amplifier, beam, laser
  sensor, noise), whose :meth:`~cvib.sim.rig.Rig.run` is the experiment (a
  :class:`~cvib.sim.rig.RigRecord`, whose :meth:`~cvib.sim.rig.RigRecord.to_record` is the
  :class:`cvib.Record` of the measured-data path) and :meth:`~cvib.sim.rig.Rig.plant` the
  exact sampled model of that chain, :meth:`~cvib.sim.rig.Rig.run_closed_loop` a
  controller run on it sample by sample;
- :mod:`cvib.sim.hil`: the exported C compiled and loaded (hardware in the loop);
- :mod:`cvib.sim.mystery`: a seeded mystery rig for lab work (:func:`~cvib.sim.mystery.mystery_rig`
  draws a beam, its patches, its noise and a disturbance from stated ranges;
  :func:`~cvib.sim.mystery.mystery_truth` gives the instructor the seed's answers).

The simulator takes the paper's values as its defaults (named constants, each saying where
it comes from or that it is an assumption); it reads no file and imports nothing from
:mod:`cvib.book`.

Examples
--------
>>> from cvib.sim import CantileverBeam
>>> round(float(CantileverBeam().natural_frequencies(1)[0]), 1)
32.8
"""

import warnings
from typing import Any

from . import beam, hil, mystery, rig
from .beam import CantileverBeam, PiezoPatch
from .mystery import MysteryRig, MysteryTruth, mystery_rig, mystery_truth
from .rig import Rig, RigRecord

__all__ = [
    "CantileverBeam",
    "MysteryRig",
    "MysteryTruth",
    "PiezoPatch",
    "Rig",
    "RigRecord",
    "beam",
    "hil",
    "mystery",
    "mystery_rig",
    "mystery_truth",
    "rig",
]


def __getattr__(name: str) -> Any:
    """``Record``, the deprecated name of :class:`~cvib.sim.rig.RigRecord` (warns)."""
    if name == "Record":
        warnings.warn(
            "cvib.sim.Record is now cvib.sim.RigRecord (cvib.Record is the measured record "
            "of the core; RigRecord.to_record() gives one)",
            DeprecationWarning,
            stacklevel=2,
        )
        return RigRecord
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
