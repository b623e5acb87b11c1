"""Stored runs (tests/data, made by tests/make_reference.py on the CPU in fp64): the CPU must
reproduce them to 1e-11, cuda:0 to 1e-10 (different summation order and fused multiply-adds)."""

from pathlib import Path

import numpy as np
import pytest

from make_reference import CASES, run

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", list(CASES))
def test_reproduces_stored_run(device, name):
    ref = np.load(DATA / f"reference_{name}.npz")
    x, D, t = run(name, device)
    tol = 1e-11 if device == "cpu" else 1e-10
    np.testing.assert_allclose(t, ref["t"], atol=1e-14)
    np.testing.assert_allclose(x, ref["x"], atol=tol)
    np.testing.assert_allclose(D, ref["D"], atol=tol)
