"""The convergence study (warpcapsule/convergence.py, `warpcapsule convergence`): Richardson
extrapolation, observed orders on manufactured and exact cases, and the command on a tiny ladder."""

import numpy as np
import pytest
import warp as wp

from helpers import make_model
from warpcapsule import cli
from warpcapsule import convergence as cv


def test_richardson_on_a_known_expansion():
    hs = np.array([1 / 8, 1 / 16, 1 / 32])
    f = 1.0 + 3.0 * hs**2 + 5.0 * hs**3
    lim, p = cv.richardson(f, hs)
    assert abs(p - 2.0) < 0.15
    assert abs(lim - 1.0) < 0.2 * abs(f[-1] - 1.0)
    assert np.isnan(cv.richardson([1.0, 2.0, 1.5], hs)[0])  # not monotone: no extrapolation
    with pytest.raises(ValueError, match="three values"):
        cv.richardson([1.0, 2.0], hs[:2])


def test_sphere_identity_order_and_error_bound():
    """Single layer of a constant density at an equator node: exact 16 pi / 3. The observed order is
    the method's (second; measured 1.86 on 16x8, 32x16, 64x32) and the extrapolated error estimate
    |f3 - f_inf| bounds the true error of the finest grid (measured 1.09e-2 against 1.02e-2)."""
    vals = []
    for N, M in ((16, 8), (32, 16), (64, 32)):
        m = make_model(**{"capsule.grid": [N, M]})
        X = m.X
        x = X / np.linalg.norm(X, axis=1)[:, None]
        u = m.velocity().single_layer(wp.array(x, dtype=m.types.vec3), np.tile([1.0, 0.0, 0.0], (len(x), 1)))
        vals.append(u[m.mesh.rings[0][M // 2 - 1][0], 0])
    exact = 16 * np.pi / 3
    lim, p = cv.richardson(vals, [1 / 16, 1 / 32, 1 / 64])
    assert 1.7 < p < 2.3
    est = abs(vals[-1] - lim)
    true = abs(vals[-1] - exact)
    assert true <= 1.2 * est and est <= 1.5 * true
    assert abs(lim - exact) < 0.1 * true


@pytest.mark.slow
def test_linear_theory_relaxation_time_limit():
    """The slowest l = 2 relaxation time of the linearised capsule (16x8, 24x12, 32x16) against the
    small-deformation theory's 12.08: observed order about two, and the extrapolated value closer
    to the theory than the finest grid's. (D_xy itself at small G is within 0.1-0.4 % of the theory on
    all three grids at kt = 0.3, not monotone: a poor case for an order.)"""
    from test_stability import _l2_times

    vals = [_l2_times(g)[0].min() for g in ([16, 8], [24, 12], [32, 16])]
    lim, p = cv.richardson(vals, [1 / 16, 1 / 24, 1 / 32])
    assert 1.4 < p < 3.0, (vals, p)
    assert abs(lim - 12.0793) < abs(vals[-1] - 12.0793), (vals, lim)


def test_command_on_a_tiny_ladder(tmp_path, capsys):
    out = tmp_path / "conv"
    rc = cli.main(["convergence", "--set", "time.t_end=0.2", "--grids", "8x4,12x6,16x8", "--dts", "0.02,0.01,0.005",
                   "--integrators", "rk2,euler", "--outputs", "D_xy@0.2,volume,theta_inf,theta2_inf", "--out", str(out)])
    assert rc == 0
    for f in ("convergence.csv", "convergence.md", "convergence.png"):
        assert (out / f).exists()
    text = (out / "convergence.md").read_text()
    assert "time rk2 fp64" in text and "time euler fp64" in text
    rows = (out / "convergence.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 3 + 3 + 3  # header, space ladder (auto), rk2 and euler time ladders
    import csv

    with open(out / "convergence.csv") as fh:
        table = list(csv.DictReader(fh))
    for r in table:  # the two inclinations (in pi) of a shape that is nearly an ellipse agree closely
        assert 0.0 < float(r["theta2_inf"]) < 0.25 and abs(float(r["theta2_inf"]) - float(r["theta_inf"])) < 0.01, r


def test_bad_output_name(capsys):
    assert cli.main(["convergence", "--outputs", "wobble"]) == 2
    assert "wobble" in capsys.readouterr().err


def test_command_ladders_the_geodesic_mesh(tmp_path, capsys):
    """`--grids g1,g2,g3` ladders the geodesic mesh (h = 2^-s) so that error against run time compares
    the families; the study re-analyses from its CSV."""
    out = tmp_path / "conv"
    rc = cli.main(["convergence", "--set", "time.t_end=0.2", "--grids", "g1,g2,g3", "--dts", "0.02,0.01,0.005",
                   "--outputs", "D_xy@0.2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rows = (out / "convergence.csv").read_text().strip().splitlines()
    assert [r.split(",")[0] for r in rows[1:4]] == ["g1", "g2", "g3"] and len(rows) == 1 + 3 + 3
    assert cli.main(["convergence", "--reanalyse", str(out)]) == 0
    assert cli.main(["convergence", "--grids", "g1,16x8"]) == 2
    assert "one mesh family per ladder" in capsys.readouterr().err
