"""Hardware in the loop on the virtual rig: the exported C, compiled, against the beam.

:func:`compile_controller` compiles the C source of :func:`cvib.export_controller` with
``gcc -std=c99 -Wall -Wextra -pedantic -Werror`` into a shared library and loads it with
``ctypes``; the :class:`CompiledController` it returns has the ``reset()``,
``step(y)`` and ``run(y)`` of :class:`cvib.export.ExportedController` (on floats for a
SISO source, on arrays through ``cvib_controller_step_n`` for one with ``CVIB_NY``
readings and ``CVIB_NU`` commands), so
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
import os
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

    The API of :class:`cvib.export.ExportedController`: a single-input single-output
    controller steps on floats through ``double cvib_controller_step(double y)``; one
    whose source defines ``CVIB_NY`` readings and ``CVIB_NU`` commands steps on arrays
    through ``void cvib_controller_step_n(const double *y, double *u)``: :meth:`step`
    takes ``ny`` readings and returns ``nu`` commands, :meth:`run` an ``N × ny`` record.

    Attributes
    ----------
    path : pathlib.Path
        The shared library.
    dt : float
        Sample time, s.
    delay_samples : int
        The computation delay the C's header states.
    u_max : float or numpy.ndarray or None
        The ``CVIB_U_MAX`` (or per actuator ``CVIB_U_MAX_EACH``) it was compiled with.
    ny, nu : int
        Readings and commands per tick (1, 1 for a SISO source).
    """

    def __init__(
        self,
        path: Path,
        dt: float,
        delay_samples: int | float,
        u_max,
        ny: int = 1,
        nu: int = 1,
        vector: bool = False,
    ):
        self.path = Path(path)
        self._lib = ctypes.CDLL(str(self.path))
        self._vector = bool(vector)
        if self._vector:
            self._y = np.zeros(ny)
            self._u = np.zeros(nu)
            ptr = ctypes.POINTER(ctypes.c_double)
            self._lib.cvib_controller_step_n.restype = None
            self._lib.cvib_controller_step_n.argtypes = [ptr, ptr]
            self._y_ptr = self._y.ctypes.data_as(ptr)
            self._u_ptr = self._u.ctypes.data_as(ptr)
        else:
            self._lib.cvib_controller_step.restype = ctypes.c_double
            self._lib.cvib_controller_step.argtypes = [ctypes.c_double]
        self._lib.cvib_controller_reset.restype = None
        self.dt = float(dt)
        self.delay_samples = delay_samples
        self.u_max = u_max
        self.ny, self.nu = int(ny), int(nu)

    def __repr__(self) -> str:
        if self.u_max is None:
            limit = "no limit"
        elif np.ndim(self.u_max) == 0:
            limit = f"CVIB_U_MAX {self.u_max:g}"
        else:
            limit = "CVIB_U_MAX_EACH {" + ", ".join(f"{v:g}" for v in self.u_max) + "}"
        shape = f"{self.ny} readings to {self.nu} command(s), " if self._vector else ""
        return f"CompiledController({self.path.name}, {shape}dt {self.dt:g} s, {limit})"

    def reset(self) -> None:
        """``cvib_controller_reset()``."""
        self._lib.cvib_controller_reset()

    def step(self, y):
        """``cvib_controller_step(y)``, or ``cvib_controller_step_n(y, u)``: the command.

        Parameters
        ----------
        y : float or array_like
            The reading ``y[k]``; the ``ny`` readings of the tick for a source with
            ``CVIB_NY``.

        Returns
        -------
        float or numpy.ndarray
            The command the C returns; the ``nu`` commands it writes (a new array).

        Raises
        ------
        ValueError
            `y` with other than ``ny`` values.
        """
        if not self._vector:
            return float(self._lib.cvib_controller_step(float(y)))
        y = np.asarray(y, dtype=float).ravel()
        if y.size != self.ny:
            raise ValueError(
                f"y must hold the controller's {self.ny} readings (CVIB_NY) of one tick, "
                f"got {y.size} value{'' if y.size == 1 else 's'}"
            )
        self._y[:] = y
        self._lib.cvib_controller_step_n(self._y_ptr, self._u_ptr)
        return self._u.copy()

    def run(self, y) -> np.ndarray:
        """:meth:`step` over a record of readings from a reset state.

        Parameters
        ----------
        y : array_like
            The readings, one per tick; ``N × ny`` for a source with ``CVIB_NY``
            (``N`` for ``ny = 1``).

        Returns
        -------
        numpy.ndarray
            The commands: ``N``, or ``N × nu``.

        Raises
        ------
        ValueError
            `y` not ``N × ny``.
        """
        self.reset()
        if not self._vector:
            return np.array([self.step(v) for v in np.asarray(y, dtype=float).ravel()])
        y = np.asarray(y, dtype=float)
        if y.ndim == 1 and self.ny == 1:
            y = y[:, None]
        if y.ndim != 2 or y.shape[1] != self.ny:
            raise ValueError(
                f"y must have shape (N, {self.ny}), one row of readings per tick (CVIB_NY), "
                f"got shape {y.shape}"
            )
        out = np.empty((y.shape[0], self.nu))
        step = self._lib.cvib_controller_step_n
        for i, row in enumerate(y):
            self._y[:] = row
            step(self._y_ptr, self._u_ptr)
            out[i] = self._u
        return out


def compile_controller(
    source: str,
    *,
    dt: float,
    u_max=None,
    workdir: str | Path | None = None,
) -> CompiledController:
    """Compile the C of :func:`cvib.export_controller` strictly and load it.

    A source with ``#define CVIB_NY`` and ``CVIB_NU`` (a design with several sensors or
    actuators) is loaded through ``cvib_controller_step_n``; a SISO one through
    ``cvib_controller_step``.

    Parameters
    ----------
    source : str
        The C source (``export_controller(design, "c")``).
    dt : float
        Its sample time in s (> 0; checked against the header's).
    u_max : float or array_like, optional
        Compiled in as ``-DCVIB_U_MAX=u_max`` (> 0): the clip and its anti-windup; for a
        source with ``CVIB_NU`` actuators also one limit per actuator (``CVIB_NU``
        values), compiled in as ``-DCVIB_U_MAX_EACH={...}``.
    workdir : str or Path, optional
        Where the source and the library are written (default: a new temporary folder);
        each call writes a library of its own name there, so two controllers compiled
        into one folder do not share their state.

    Returns
    -------
    CompiledController

    Raises
    ------
    RuntimeError
        No ``gcc`` on PATH, or the source does not compile with :data:`GCC_FLAGS` (the
        compiler's message is included).
    ValueError
        `dt` not the header's sample time, or a non-positive `u_max`, or one with
        neither 1 nor ``CVIB_NU`` values.

    Examples
    --------
    >>> import shutil, numpy as np, control, cvib
    >>> plant = control.ss([[0.9]], [[1.0]], [[1.0]], 0, 0.01)
    >>> d = cvib.design(plant, 1.0, 1.0, 1.0, 0.1, delay_samples=1)
    >>> if shutil.which("gcc"):
    ...     k = compile_controller(cvib.export_controller(d, "c"), dt=0.01)
    ...     print(k.delay_samples, round(k.step(0.0), 12))
    ... else:
    ...     print(1, 0.0)
    1 0.0

    Two sensors, one actuator: ``step`` takes both readings.

    >>> p2 = control.ss([[0.9]], [[1.0]], [[1.0], [0.5]], 0, 0.01)
    >>> d2 = cvib.design(p2, 1.0, 1.0, 1.0, 0.1 * np.eye(2), delay_samples=1)
    >>> if shutil.which("gcc"):
    ...     k2 = compile_controller(cvib.export_controller(d2, "c"), dt=0.01, u_max=1.0)
    ...     print(k2.ny, k2.nu, k2.step([0.0, 0.0]).round(12))
    ... else:
    ...     print(2, 1, [0.0])
    2 1 [0.]
    """
    dt = check_positive("dt", dt)
    gcc = shutil.which("gcc")
    if gcc is None:
        raise RuntimeError("gcc not found on PATH (apt-get install gcc): cannot compile the C")
    found = re.search(r"sample time\s*\n?\s*\*?\s*([0-9.eE+-]+) s", source)
    if found and not np.isclose(float(found.group(1)), dt, rtol=1e-9):
        raise ValueError(f"dt = {dt:g} s is not the source's sample time {found.group(1)} s")
    delay = re.search(r"([0-9.]+) sample\(s\) of computation delay", source)
    ny = re.search(r"^#define CVIB_NY (\d+)$", source, flags=re.MULTILINE)
    nu = re.search(r"^#define CVIB_NU (\d+)$", source, flags=re.MULTILINE)
    vector = ny is not None and nu is not None
    ny, nu = (int(ny.group(1)), int(nu.group(1))) if vector else (1, 1)
    defines = []
    if u_max is not None:
        if np.ndim(u_max) == 0:
            u_max = check_positive("u_max", u_max)
            defines.append(f"-DCVIB_U_MAX={u_max!r}")
        else:
            limits = np.asarray(u_max, dtype=float).ravel()
            if limits.size not in (1, nu):
                raise ValueError(
                    f"u_max must be one limit or {nu} (one per actuator, CVIB_NU), "
                    f"got {limits.size}"
                )
            for j, v in enumerate(limits):
                check_positive(f"u_max[{j}]", v)
            if limits.size == 1:
                u_max = float(limits[0])
                defines.append(f"-DCVIB_U_MAX={u_max!r}")
            else:
                u_max = limits
                values = ", ".join(repr(float(v)) for v in limits)
                defines.append(f"-DCVIB_U_MAX_EACH={{{values}}}")
    folder = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="cvib-hil-"))
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "controller.c").write_text(source)
    # a new name per compile: the loader caches a library by its path, so a second
    # library written over the first would be the first (with its state) again
    fd, name = tempfile.mkstemp(prefix="libcvib_controller_", suffix=".so", dir=folder)
    os.close(fd)
    lib = Path(name)
    done = subprocess.run(
        [gcc, *GCC_FLAGS, *defines, "controller.c", "-o", lib.name, "-lm"],
        cwd=folder,
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        raise RuntimeError(f"the exported C does not compile cleanly:\n{done.stderr}")
    steps = check_delay("delay_samples", float(delay.group(1))) if delay else 0
    return CompiledController(lib, dt, steps, u_max, ny, nu, vector)
