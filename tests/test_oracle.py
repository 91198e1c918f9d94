"""The NumPy oracle (oracle/sh.py, oracle/lpv.py): the SH convention and the
propagation constants, checked by quadrature."""

from __future__ import annotations

import numpy as np

from deltafield.oracle import lpv, sh


def _sphere_quadrature(n=200_000, seed=3):
    rng = np.random.default_rng(seed)
    w = rng.normal(size=(n, 3))
    return w / np.linalg.norm(w, axis=1, keepdims=True), 4 * np.pi / n


def test_clamped_cosine_coefficients_are_the_projection():
    w, d_omega = _sphere_quadrature()
    n = np.array([0.3, -0.5, 0.81])
    n /= np.linalg.norm(n)
    f = np.maximum(0.0, w @ n)
    projected = (sh.basis(w) * f[:, None]).sum(axis=0) * d_omega
    assert np.allclose(projected, sh.clamped_cos(n), atol=5e-3)


def test_basis_is_orthonormal():
    w, d_omega = _sphere_quadrature()
    y = sh.basis(w)
    gram = y.T @ y * d_omega
    assert np.allclose(gram, np.eye(4), atol=5e-3)


def test_vpl_emits_its_flux():
    """I(w) = Phi / pi max(0, n.w) integrates to Phi: the DC term times 2 sqrt(pi)."""
    coeffs = sh.vpl_coeffs(np.array([2.0, 1.0, 0.5]), np.array([0.0, 0.0, 1.0]))
    assert np.allclose(coeffs[:, 0] * 2 * np.sqrt(np.pi), [2.0, 1.0, 0.5])


def test_face_solid_angles():
    far, side = [], []
    for normal, _, omega in sh.propagation_faces(np.array([1.0, 0.0, 0.0])):
        (far if normal[0] > 0.5 else side).append(omega)
    assert np.isclose(far[0], 0.4007, atol=1e-4)
    assert np.allclose(side, 0.4234, atol=1e-4) and len(side) == 4
    total = sum(o for a in sh.AXES for _, _, o in sh.propagation_faces(a))
    assert np.isclose(total, 4 * np.pi, rtol=1e-9)


def test_flux_is_conserved_through_an_interior_step():
    """Measured: the step conserves flux to rounding (the 30 faces cover 4 pi and
    every re-emitted lobe integrates to its flux)."""
    rng = np.random.default_rng(5)
    vol = lpv.empty_volume(12)
    n = rng.normal(size=(3,))
    vol[6, 6, 6] = sh.vpl_coeffs(np.array([1.0, 2.0, 3.0]), n / np.linalg.norm(n))
    vol[5, 6, 7] += rng.normal(size=(3, 4)) * 0.1 + sh.vpl_coeffs(np.ones(3), np.array([0, 1.0, 0]))
    before = vol[..., 0].sum(axis=(0, 1, 2)) * 2 * np.sqrt(np.pi)
    after = lpv.propagate_step(vol)[..., 0].sum(axis=(0, 1, 2)) * 2 * np.sqrt(np.pi)
    assert np.allclose(after, before, rtol=1e-9)


def test_inverse_square_bias_of_a_propagated_vpl():
    """Irradiance along a VPL's lobe after the paper's 32 steps, against I/r^2.

    Measured ratios (docs/radiometry.md): 0.91 at 2 cells, 0.84 at 3, 0.71 at 4,
    0.41 at 7, 0.10 at 10, 0.016 at 12. The 2-band face propagation is
    diffusive: light reaches d cells in roughly d^2/3 steps, so 32 steps hold the
    near field and lose the far field; the normalisation (I / s^2, factor 1) is
    right where the field has arrived (2..3 cells within 16%), and with 160 steps
    the ratio over 2..8 cells lies in 1.03..1.15.
    """
    size, at = 48, 8
    vol = np.zeros((size, size, size, 1, 4))
    c = size // 2
    vol[c, c, at] = sh.vpl_coeffs(np.ones(1), np.array([1.0, 0.0, 0.0]))
    receiver = np.array([-1.0, 0.0, 0.0])

    def ratios(steps):
        acc = lpv.propagate(vol, steps)
        out = []
        for d in range(2, 13):
            e = sh.irradiance(acc[c, c, at + d], receiver, 1.0)[0]
            out.append(e / (1.0 / np.pi / d**2))
        return np.array(out)

    r32 = ratios(32)
    assert 0.84 <= r32[0] <= 1.0 and 0.76 <= r32[1] <= 0.92  # 2 and 3 cells
    assert np.all(np.diff(r32) < 0)  # the far field has not arrived yet
    r160 = ratios(160)
    assert np.all((r160[:7] > 1.0) & (r160[:7] < 1.2))  # 2..8 cells, near steady state
