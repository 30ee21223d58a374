"""Hardware in the loop on the virtual rig: the exported C, compiled, against the beam.

:func:`compile_controller` compiles the C source of :func:`cvib.export_controller` with
``gcc -std=c99 -Wall -Wextra -pedantic -Werror`` into a shared library and loads it with
``ctypes``; the :class:`CompiledController` it returns has the ``reset()`` and
``step(y)`` of :class:`cvib.export.ExportedController`, so
:meth:`cvib.sim.rig.Rig.run_closed_loop` runs the compiled code sample by sample against
the rig's exact sampled beam: its computation delay, the amplifier's limit, the analog
anti-alias filter, the ADC and DAC, the sensor noise and the raw reading. That is the loop
a real-time target runs, with the beam simulated.

Examples
--------
>>> import shutil, numpy as np, control, cvib
>>> from cvib.sim import hil
>>> plant = control.ss([[0.9, 0.2], [-0.2, 0.9]], [[0.0], [1.0]], [[1.0, 0.0]], 0, 0.01)
>>> d = cvib.design(plant, plant.C.T @ plant.C, 1.0, plant.B @ plant.B.T, 0.1,
...                 delay_samples=1)
>>> if shutil.which("gcc"):
...     k = hil.compile_controller(cvib.export_controller(d, "c"), dt=0.01, u_max=1.0)
...     ref = cvib.export.ExportedController(cvib.export_controller(d, "json"), u_max=1.0)
...     y = np.random.default_rng(0).standard_normal(50)
...     print(bool(np.allclose(k.run(y), ref.run(y), rtol=0, atol=1e-12)))
... else:
...     print(True)
True
"""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .._lti import check_delay
from .._validate import check_positive

__all__ = ["GCC_FLAGS", "CompiledController", "compile_controller"]

#: The flags the exported C must compile cleanly with (warnings are errors).
GCC_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-O2", "-fPIC", "-shared")


class CompiledController:
    """A compiled exported controller, loaded with ``ctypes`` (:func:`compile_controller`).

    Attributes
    ----------
    path : pathlib.Path
        The shared library.
    dt : float
        Sample time, s.
    delay_samples : int
        The computation delay the C's header states.
    u_max : float or None
        The ``CVIB_U_MAX`` it was compiled with.
    """

    def __init__(self, path: Path, dt: float, delay_samples: int | float, u_max: float | None):
        self.path = Path(path)
        self._lib = ctypes.CDLL(str(self.path))
        self._lib.cvib_controller_step.restype = ctypes.c_double
        self._lib.cvib_controller_step.argtypes = [ctypes.c_double]
        self._lib.cvib_controller_reset.restype = None
        self.dt = float(dt)
        self.delay_samples = delay_samples
        self.u_max = u_max

    def __repr__(self) -> str:
        limit = "no limit" if self.u_max is None else f"CVIB_U_MAX {self.u_max:g}"
        return f"CompiledController({self.path.name}, dt {self.dt:g} s, {limit})"

    def reset(self) -> None:
        """``cvib_controller_reset()``."""
        self._lib.cvib_controller_reset()

    def step(self, y: float) -> float:
        """``cvib_controller_step(y)``: the command for the reading ``y``.

        Parameters
        ----------
        y : float
            The reading ``y[k]``.

        Returns
        -------
        float
            The command the C returns.
        """
        return float(self._lib.cvib_controller_step(float(y)))

    def run(self, y) -> np.ndarray:
        """:meth:`step` over a record of readings from a reset state.

        Parameters
        ----------
        y : array_like
            The readings, one per tick.

        Returns
        -------
        numpy.ndarray
            The commands.
        """
        self.reset()
        return np.array([self.step(v) for v in np.asarray(y, dtype=float).ravel()])


def compile_controller(
    source: str,
    *,
    dt: float,
    u_max: float | None = None,
    workdir: str | Path | None = None,
) -> CompiledController:
    """Compile the C of :func:`cvib.export_controller` strictly and load it.

    Parameters
    ----------
    source : str
        The C source (``export_controller(design, "c")``).
    dt : float
        Its sample time in s (> 0; checked against the header's).
    u_max : float, optional
        Compiled in as ``-DCVIB_U_MAX=u_max`` (> 0): the clip and its anti-windup.
    workdir : str or Path, optional
        Where the library is written (default: a new temporary folder).

    Returns
    -------
    CompiledController

    Raises
    ------
    RuntimeError
        No ``gcc`` on PATH, or the source does not compile with :data:`GCC_FLAGS` (the
        compiler's message is included).
    ValueError
        `dt` not the header's sample time, or a non-positive `u_max`.

    Examples
    --------
    >>> import shutil, control, cvib
    >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> d = cvib.design(plant, 1.0, 1.0, 1.0, 0.1, delay_samples=1)
    >>> if shutil.which("gcc"):
    ...     k = compile_controller(cvib.export_controller(d, "c"), dt=0.01)
    ...     print(k.delay_samples, round(k.step(0.0), 12))
    ... else:
    ...     print(1, 0.0)
    1 0.0
    """
    dt = check_positive("dt", dt)
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH (apt-get install gcc): cannot compile the C")
    found = re.search(r"sample time\s*\n?\s*\*?\s*([0-9.eE+-]+) s", source)
    if found and not np.isclose(float(found.group(1)), dt, rtol=1e-9):
        raise ValueError(f"dt = {dt:g} s is not the source's sample time {found.group(1)} s")
    delay = re.search(r"([0-9.]+) sample\(s\) of computation delay", source)
    defines = []
    if u_max is not None:
        u_max = check_positive("u_max", u_max)
        defines.append(f"-DCVIB_U_MAX={u_max!r}")
    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="cvib-hil-"))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "controller.c").write_text(source)
    lib = folder / "libcvib_controller.so"
    done = subprocess.run(
        [gcc, *GCC_FLAGS, *defines, "controller.c", "-o", lib.name, "-lm"],
        cwd=folder,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise RuntimeError(f"the exported C does not compile cleanly:\n{done.stderr}")
    steps = check_delay("delay_samples", float(delay.group(1))) if delay else 0
    return CompiledController(lib, dt, steps, u_max)
