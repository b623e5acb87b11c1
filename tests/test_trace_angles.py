"""The trace's two inclinations (warpcapsule.diagnostics): deformation()'s theta, the direction of the longest
radius, and trace_l2_angle, the phase of the l = 2 harmonic of r(phi), which is the small-deformation theory's
theta (theory.rotation_theory). Known answers on curves given in closed form."""

import numpy as np
import pytest

from warpcapsule import diagnostics


def rotated_ellipse(n, theta0, a=1.1, b=0.9, shift=(0.3, -0.2)):
    s = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    R = np.array([[np.cos(theta0), -np.sin(theta0)], [np.sin(theta0), np.cos(theta0)]])
    return (R @ np.vstack([a * np.cos(s), b * np.sin(s)])).T + np.asarray(shift)


@pytest.mark.parametrize("theta0", [0.7, -0.3, 1.5])
@pytest.mark.parametrize("n", [12, 24])
def test_both_angles_of_an_ellipse_are_its_axis(theta0, n):
    """A shifted, rotated ellipse sampled at n points, in either orientation: both angles are theta0 to
    1e-12 and 1e-6 (measured 1e-14, and 1.6e-7 on 12 points: the longest radius from 2048 spline points and a
    parabola; 1e-13 on 24): the ellipse's r(phi) has only even harmonics in phase with its axis."""
    p = rotated_ellipse(n, theta0)
    for q in (p, p[::-1]):
        np.testing.assert_allclose(diagnostics.trace_l2_angle(q), theta0, atol=1e-12)
        np.testing.assert_allclose(diagnostics.deformation(q)[1], theta0, atol=1e-6)


def test_an_l4_harmonic_turns_the_longest_radius_but_not_the_l2_angle():
    """r = 1 + a cos 2(phi - 0.6) + b cos 4(phi - 0.1), a = 0.05, b = 0.004 (b/a about the l = 4 share of a
    capsule's trace at lambda = 5, G = 0.0125: 0.058): the l = 2 angle stays 0.6 to the trace spline's
    interpolation error (measured 6.0e-6, 2.9e-7, 1.7e-8 on 24, 48, 96 points: order 4), while the longest
    radius turns by the root of d r / d phi = 0, -0.079858 (measured -0.07869, -0.07974, -0.07984: the spline's
    error on 24 points is 1.2e-3)."""
    from scipy.optimize import brentq

    th2, th4, a, b = 0.6, 0.1, 0.05, 0.004
    turn = brentq(lambda d: -2 * a * np.sin(2 * d) - 4 * b * np.sin(4 * (d + th2 - th4)), -0.3, 0.0)
    errs = []
    for n, tol in ((24, 2e-3), (48, 3e-4), (96, 1e-4)):
        ph = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        r = 1 + a * np.cos(2 * (ph - th2)) + b * np.cos(4 * (ph - th4))
        p = np.c_[r * np.cos(ph), r * np.sin(ph)]
        errs.append(abs(diagnostics.trace_l2_angle(p) - th2))
        np.testing.assert_allclose(diagnostics.deformation(p)[1] - th2, turn, atol=tol)
    assert errs[0] < 1e-5 and errs[1] < errs[0] / 10 and errs[2] < errs[1] / 10, errs
