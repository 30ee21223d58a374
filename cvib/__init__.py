"""cvib: the helper package of the cvib-book replication.

A modal piezo-cantilever simulator, excitation signals, N4SID subspace identification and
LQG design, working on ``control.StateSpace`` objects, to reproduce *Linear System
Identification and Vibration Control of End-Effector for Industrial Robots* (Appl. Sci. 2020,
10(23), 8537).
"""

# Modules, bottom of the stack first: the paper's numbers, metrics, signals and the beam;
# the virtual rig and N4SID; the identification sweeps and comparisons; LQG design.
from . import analysis, beam, lqg, metrics, paper, protocol, rig, signals, subspace, sweeps
from .beam import CantileverBeam, PiezoPatch
from .rig import Record, run_experiment
from .subspace import IdentifiedModel, n4sid

__version__ = "0.1.0"
__all__ = [
    "CantileverBeam",
    "IdentifiedModel",
    "PiezoPatch",
    "Record",
    "__version__",
    "analysis",
    "beam",
    "lqg",
    "metrics",
    "n4sid",
    "paper",
    "protocol",
    "rig",
    "run_experiment",
    "signals",
    "subspace",
    "sweeps",
]
