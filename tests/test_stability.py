"""Linear stability about the unstressed shape (warpcapsule/stability.py).

Energy-consistent scheme: every eigenvalue of the velocity linearised at rest has Re <= 0 (neutral:
the six rigid motions and the volume, which the volume constraint holds) for every law, the sphere and a spheroid; the slowest shape modes approach
the theory's 12.08 and 1.358. The seed's scheme grows grid-scale modes: measured here its largest
growth rate x G is 0.0578 on 16x8, matching the independent measurement 0.058 quoted in issue 2.
"""

import numpy as np
import pytest

from helpers import make_model
from warpcapsule import stability


l2_relaxation_times = stability.l2_relaxation_times


@pytest.mark.parametrize("law", ["seed", "skalak", "neo-hookean"])
@pytest.mark.parametrize("grid", [[8, 4], [16, 8]])
def test_energy_scheme_has_no_growing_mode(law, grid):
    m = make_model(**{"capsule.grid": grid, "membrane.law": law, "membrane.G": 1.0, "membrane.C": 5.0})
    sp = stability.spectrum(m)
    assert sp.n_rigid == 7  # six rigid motions and the volume (held by the volume constraint)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def test_energy_scheme_spheroid_has_no_growing_mode():
    m = make_model(**{"capsule.grid": [12, 6], "capsule.shape": "spheroid", "capsule.aspect": 2.0,
                      "capsule.theta0": 0.4, "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def _l2_times(grid):
    m = make_model(**{"capsule.grid": grid, "membrane.G": 1.0})
    taus = l2_relaxation_times(m, stability.linearised_velocity(m))
    return taus[taus > 5], taus[taus < 5]


def test_relaxation_times_approach_theory():
    """Measured l = 2 times (default scheme): 16x8 slow 12.69-13.01, fast 1.62-1.65;
    24x12 slow 12.37-12.53, fast 1.46-1.47 (theory 12.08, 1.358; the seed's own 16x8 run gave 12.7)."""
    slow, fast = _l2_times([16, 8])
    assert len(slow) >= 3 and len(fast) >= 3
    np.testing.assert_allclose(slow.min(), 12.08, rtol=0.06)
    np.testing.assert_allclose(fast.min(), 1.358, rtol=0.25)


@pytest.mark.slow
def test_relaxation_times_converge():
    s16, f16 = _l2_times([16, 8])
    s24, f24 = _l2_times([24, 12])
    assert abs(s24.min() - 12.08) < 0.6 * abs(s16.min() - 12.08)
    assert abs(f24.min() - 1.358) < 0.6 * abs(f16.min() - 1.358)


def test_seed_scheme_grows_grid_scale_modes():
    m = make_model(**{"capsule.grid": [16, 8], "membrane.forces": "seed", "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable > 20
    np.testing.assert_allclose(sp.max_real, 0.058, rtol=0.05)


def test_energy_scheme_no_growing_mode_24x12():
    m = make_model(**{"capsule.grid": [24, 12], "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real  # measured -0.0139


@pytest.mark.slow
@pytest.mark.parametrize("grid", [[32, 16]])
def test_energy_scheme_no_growing_mode_fine(grid):
    m = make_model(**{"capsule.grid": grid, "membrane.G": 1.0})
    sp = stability.spectrum(m)
    assert sp.n_unstable == 0 and sp.max_real < 0, sp.max_real


def test_the_spectrum_refuses_capsules_of_different_G(capsys):
    """sigma G is in units of E h / (mu a) of one G: capsules with their own different G are refused
    before the eigen-analysis, naming the values."""
    from warpcapsule import cli

    two = ["stability", "pair", "--set", "capsule.0.grid=[8, 4]", "--set", "capsule.1.grid=[8, 4]"]
    assert cli.main([*two, "--set", "capsule.1.membrane.G=0.2"]) == 2
    assert "different membrane.G (0.05, 0.2)" in capsys.readouterr().err
