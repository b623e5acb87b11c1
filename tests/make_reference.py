"""Regenerate tests/data/reference_*.npz, the stored runs of test_regression.py (CPU, fp64).

    python tests/make_reference.py
Only rerun when a change of results is intended, and say so in the commit message.
"""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from helpers import make_model  # noqa: E402

from warpcapsule import simulation  # noqa: E402

CASES = {
    "energy_16x8": {"capsule.grid": [16, 8], "membrane.G": 0.05, "time.integrator": "rk2", "time.dt": 0.01, "time.t_end": 0.5,
                    "output.every": 10},
    "seed_16x8": {"capsule.grid": [16, 8], "membrane.G": 0.05, "membrane.forces": "seed",
                  "time.integrator": "euler", "time.dt": 0.005, "time.t_end": 0.5, "output.every": 20},
}


def run(name, device="cpu"):
    m = make_model(device, **CASES[name])
    s = simulation.Simulation(m)
    r = s.run()
    assert r.ok
    return s.state.x.numpy().astype(np.float64), s.series("D_xy"), s.series("t")


if __name__ == "__main__":
    out = Path(__file__).parent / "data"
    out.mkdir(exist_ok=True)
    for name in CASES:
        x, D, t = run(name)
        np.savez(out / f"reference_{name}.npz", x=x, D=D, t=t)
        print(name, D[-1])
