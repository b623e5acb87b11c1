"""Quick start: a bundled scene with an override, run, and its D_xy as an array.

    python examples/quickstart.py
"""

import warpcapsule as wc

sim = wc.simulate(wc.load_scene("default", {"membrane.G": 0.1, "time.t_end": 0.5}))
t, D = sim.series("t"), sim.series("D_xy")
print(f"{sim.result.status}: D_xy(kt = {t[-1]:g}) = {D[-1]:.4f}, linear theory {wc.theory.D_theory([t[-1]], 0.1)[0]:.4f}")
