"""Relaxation after the flow stops (seed §4.8, §5): the relaxation time from D_xy(t).

With the shear stopped at t_stop, a deformed capsule relaxes to its unstressed shape and
D_xy - D_xy^0 decays as a sum of exponentials; late in the decay the slowest one dominates and
ln(D_xy - D_xy^0) is a straight line against the dimensionless time t E h / (mu a) = (kt - kt_stop) / G.
`fit_relaxation` fits that line over a window (scipy.optimize.curve_fit) and returns tau = -1 / slope
(units mu a / (E h)) with its standard error from the fit's covariance, the window, and the rms
residual of the fit in ln(D - D^0), and `local`: tau over three consecutive thirds of the window
(equal for a single exponential; a rise says the decay is not one, so quote the window). The theory's two times for a sphere are
12.08 and 1.358 (theory.relaxation_times); the seed's own computation gave 12.7 (sphere) and 7.0
(b/c = 2 spheroid).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class RelaxationFit:
    tau: float  # mu a / (E h)
    window: tuple  # (start, end) in t E h / (mu a) after the stop
    residual: float  # rms residual of ln(D - D0) about the fitted line
    points: int
    amplitude: float  # D - D0 at the start of the window
    tau_err: float = float("nan")  # standard error of tau (the fit's covariance; nan with 3 points or fewer)
    local: tuple = ()  # ((start, end, tau), ...): the same fit over consecutive parts of the window


def local_taus(s, ly, parts: int = 3) -> tuple:
    """tau fitted separately over `parts` consecutive, equal-length parts of a window (s the
    dimensionless times, ly = ln(D - D0) there): constant for one exponential, rising from the faster
    modes' mix towards the slowest time when several decay at once."""
    out = []
    edges = np.linspace(s[0], s[-1], parts + 1)
    for a, b in zip(edges[:-1], edges[1:]):
        sel = (s >= a - 1e-12) & (s <= b + 1e-12)
        if sel.sum() >= 3:
            out.append((float(a), float(b), float(-1.0 / np.polyfit(s[sel], ly[sel], 1)[0])))
    return tuple(out)


def fit_relaxation(t, D, D0: float, t_stop: float, G: float, start: float | None = None,
                   floor: float = 1e-4) -> RelaxationFit:
    """Least-squares fit of ln(D - D0) = c - s / tau over the window after the flow stops.

    t, D: frame times (kt) and D_xy. The window starts at `start` (t E h/(mu a) after the stop;
    default 4, i.e. three of the fast theory times 1.36) and ends where D - D0 falls below
    `floor` (or at the end of the record).
    """
    t = np.asarray(t, float)
    D = np.asarray(D, float)
    s = (t - t_stop) / G
    start = 4.0 if start is None else start
    y = D - D0
    sel = (s >= start) & (y > floor)
    idx = np.nonzero(sel)[0]
    if idx.size < 3:
        raise ValueError("fit_relaxation: fewer than 3 frames in the window; run longer after the stop or lower `start`")
    # the window ends at the first frame below the floor after it starts
    last = idx[0]
    while last + 1 < len(s) and sel[last + 1]:
        last += 1
    w = np.arange(idx[0], last + 1)
    from scipy.optimize import curve_fit

    def line(x, c, slope):
        return c + slope * x

    ly = np.log(y[w])
    p0 = np.polyfit(s[w], ly, 1)[::-1]
    (c, slope), cov = curve_fit(line, s[w], ly, p0=p0)
    res = ly - line(s[w], c, slope)
    tau = -1.0 / slope
    err = float(np.sqrt(cov[1, 1]) / slope ** 2) if w.size > 3 and np.all(np.isfinite(cov)) else float("nan")
    return RelaxationFit(tau=float(tau), window=(float(s[w[0]]), float(s[w[-1]])),
                         residual=float(np.sqrt(np.mean(res**2))), points=int(w.size), amplitude=float(y[w[0]]),
                         tau_err=err, local=local_taus(s[w], ly))
