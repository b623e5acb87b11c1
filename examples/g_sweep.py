"""A small sweep over G, each run to its file, and the final D_xy read back from the files.

    python examples/g_sweep.py [OUTDIR]
"""

import sys
from pathlib import Path

import warpcapsule as wc

out = Path(sys.argv[1] if len(sys.argv) > 1 else "g_sweep")
out.mkdir(parents=True, exist_ok=True)
for G in (0.025, 0.05, 0.1):
    path = out / f"G{G:g}.h5"
    if not path.exists():
        wc.simulate(wc.load_scene("default", {"membrane.G": G, "time.t_end": 0.5}), output=path)
    run = wc.read_run(path)
    print(f"G = {G:g}: D_xy(kt = {run.t[-1]:g}) = {run.D_xy[-1]:.4f} ({run.attrs['status']})")
