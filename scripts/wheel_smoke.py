"""Smoke test of an installed cvib wheel, run from outside the checkout by ``.ci/run``.

Usage: ``python wheel_smoke.py CHECKOUT`` in a virtual environment that has the wheel and
its dependencies only, at the versions pinned in requirements.txt (installed with it as
constraints), from a directory outside ``CHECKOUT``. It checks
that ``cvib`` is imported from the installed wheel and not from the checkout, reads the
paper's published model from the wheel's package data (``cvib.book.paper``), identifies a
short record of the virtual rig and designs an LQG controller on the identified model.
Exits non-zero, with the reason, on the first failure.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path


def main(checkout: Path) -> None:
    """Check that cvib comes from an installed wheel, then :func:`exercise` it."""
    import cvib

    here = Path(cvib.__file__).resolve()
    assert checkout not in here.parents, f"cvib imported from the checkout: {here}"
    assert "site-packages" in here.parts, f"cvib not from an installed wheel: {here}"
    print(f"cvib {cvib.__version__} from {here.parent}")
    exercise()


def exercise() -> None:
    """Package data, the rig, n4sid and an LQG design: what a user of the wheel meets first.

    ``tests/test_wheel_smoke.py`` runs this from the checkout, so that an API change that
    breaks the script fails the unit tests, not only CI's last stage.
    """
    import numpy as np

    import cvib
    from cvib import design, lqg, n4sid, signals
    from cvib.book import paper
    from cvib.sim import rig

    def first_pair_hz(poles, dt):
        f, _ = cvib.analysis.pole_frequencies(poles[poles.imag > 0], dt)
        return float(f[np.argmin(np.abs(f - 32.8))])

    published = paper.published_model(0.005)  # package data, read on demand
    assert published.nstates == 4 and published.dt == 0.005, published
    f_pub = first_pair_hz(np.linalg.eigvals(published.A), 0.005)
    assert abs(f_pub - 32.8) < 1.0, f_pub
    print(f"published model: 4 states at dt = 5 ms, light pair at {f_pub:.1f} Hz")

    from cvib import datasets  # the records and studies the book reads, shipped as data

    arm = cvib.load_record(
        datasets.path("robot-arm"), u="robot_arm_dat[0]", y="robot_arm_dat[1]", dt=1.0
    )
    studies = datasets.studies()
    assert len(arm) == 1024 and "chain_study" in studies, (len(arm), studies)
    assert datasets.load_benchmark("peers")["rows"], "benchmark results not shipped"
    print(f"shipped data: the robot arm ({len(arm)} samples), {len(studies)} stored studies")

    fs = 200.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # aliasing of the 2nd mode at 200 Hz
        u = signals.prbs(10.0, fs, rng=0)
        record = rig.Rig(fs).run(u, rng=1)
        fit = n4sid(record.u, record.y, 4, dt=1.0 / fs)
    assert np.all(np.abs(fit.poles) < 1.0), fit.poles
    f_id = first_pair_hz(fit.poles, 1.0 / fs)
    assert abs(f_id - 32.8) < 0.5, f_id  # the beam's first mode
    print(f"identified from {len(record.u)} samples at {fs:g} Hz: first mode {f_id:.2f} Hz")

    controller = design(fit.model, *lqg.output_weighting(fit.model, 0.1, 0.1))
    rho = float(np.max(np.abs(controller.closed_loop_poles)))
    assert rho < 1.0, rho
    s35 = abs(cvib.sensitivity(controller, [35.0])[0])
    assert s35 < 1.0, s35
    print(f"LQG design: closed loop stable (spectral radius {rho:.3f}), |S(35 Hz)| {s35:.2f}")
    print("wheel smoke test passed")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(Path(sys.argv[1]).resolve())
