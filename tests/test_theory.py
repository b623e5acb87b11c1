"""The small-deformation theory module against the seed's statements (§4.1, §4.3, §4.8)."""

import numpy as np
import pytest

from warpcapsule import theory


@pytest.mark.parametrize("G", [0.0125, 0.05, 0.2])
def test_steady_deformation_is_25G_over_4(G):
    np.testing.assert_allclose(theory.D_steady(G), 25 * G / 4, rtol=1e-12)
    np.testing.assert_allclose(theory.D_theory([60.0], G)[0], 25 * G / 4, rtol=1e-8)


def test_initial_slope_is_one_half():
    t = np.array([1e-6])
    np.testing.assert_allclose(theory.D_theory(t, 0.05)[0] / t[0], 0.5, rtol=1e-4)


def test_relaxation_times():
    slow, fast = theory.relaxation_times()
    np.testing.assert_allclose([slow, fast], [12.0793, 1.35821], rtol=1e-5)  # seed quotes 12.1 and 1.36


def test_neo_hookean_and_skalak_C1_share_the_seed_linear_theory():
    for law in ("neo-hookean", "skalak"):
        np.testing.assert_allclose(theory.D_steady(0.05, law=law, C=1.0), theory.D_steady(0.05), rtol=1e-12)


def test_thickness_theory_is_sinusoidal():
    phi = np.linspace(0, np.pi, 5)
    h = theory.thickness_theory(phi, 30.0, 0.0125)
    assert h[1] < 1 < h[3]  # stretched in the first quadrant, compressed in the second (seed §4.6)
