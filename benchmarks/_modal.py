"""A small modal model of a lightly damped structure, for the many-mode benchmarks.

Each mode ``k`` is the continuous 2-state block ``[[0, 1], [-ω_k², -2 ζ_k ω_k]]`` with
random input and output participation (mode shapes), discretised exactly (zero-order
hold, one ``expm`` per block), so the discrete system has ``2 · n_modes`` states whatever
their number, without the ill-conditioned polynomials of a summed transfer function.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def modal_system(freqs_hz, zetas, n_inputs, n_outputs, dt, rng):
    """Discrete ``(A, B, C, D)`` (D = 0) of a modal structure, displacement outputs."""
    blocks, bs, cs = [], [], []
    for f, z in zip(freqs_hz, zetas, strict=True):
        w = 2 * np.pi * f
        Ac = np.array([[0.0, 1.0], [-(w**2), -2 * z * w]])
        phi_in = rng.standard_normal(n_inputs)
        phi_out = rng.standard_normal(n_outputs)
        Bc = np.vstack([np.zeros(n_inputs), w**2 * phi_in])  # unit static gain per mode
        M = np.zeros((2 + n_inputs, 2 + n_inputs))
        M[:2, :2], M[:2, 2:] = Ac * dt, Bc * dt
        E = scipy.linalg.expm(M)
        blocks.append(E[:2, :2])
        bs.append(E[:2, 2:])
        cs.append(np.outer(phi_out, [1.0, 0.0]))
    A = scipy.linalg.block_diag(*blocks)
    B = np.vstack(bs)
    C = np.hstack(cs)
    return A, B, C, np.zeros((n_outputs, n_inputs))


def simulate(A, B, C, D, u):
    """Output of the discrete system for inputs ``u`` (N, m) from rest."""
    x = np.zeros(A.shape[0])
    out = np.empty((len(u), C.shape[0]))
    for k in range(len(u)):
        out[k] = C @ x + D @ u[k]
        x = A @ x + B @ u[k]
    return out
