"""The periodic Stokeslet sum by Ewald splitting on a sheared lattice (issue 17).

    far_i = sum_j S_per(x_i - y_j) . q_j,    S_per(r) = sum_n S(r + n A)  (Hasimoto 1959)

for targets x_i and point sources y_j of strength q_j (units as the free-space far field,
components/far_field.py: u = far / (8 pi mu)). The lattice vectors are the rows of
A = [[Lx, 0, 0], [dx, Ly, 0], [0, 0, Lz]]: a box sheared by the accumulated strain, dx = gamma Ly
reduced to [-Lx/2, Lx/2) (Lees & Edwards 1972: the lattice at gamma + Lx/Ly is the same lattice).

Derivation of the split. S = (I lap - grad grad) h with h = -r, whose transform is 8 pi / k^4. Split
it as 8 pi / k^4 = h^F + h^R with h^F = 8 pi / k^4 (1 + k^2 / 4 xi^2) exp(-k^2 / 4 xi^2) (Hasimoto's). With
the transforms of erf(xi r) / r (4 pi exp(-k^2/4xi^2) / k^2) and of its radial Poisson solution,
dh^F/dr = -erf(xi r), so dh^R/dr = -erfc(xi r) and d2h^R/dr2 = (2 xi / sqrt(pi)) exp(-xi^2 r^2); for a
radial h, (I lap - grad grad) h = (h'' + h'/r) I - (h'' - h'/r) r r / r^2, hence (with the sign of h)
  S^R(r) = (erfc(xi r)/r - (2 xi/sqrt(pi)) e^{-xi^2 r^2}) I + (erfc(xi r)/r + (2 xi/sqrt(pi)) e^{-xi^2 r^2}) r r / r^2,
  S^F(k) = 8 pi (I - k k / k^2)(1/k^2 + 1/(4 xi^2)) exp(-k^2 / 4 xi^2),
S^F(r -> 0) = 4 xi / sqrt(pi) I (the self term of a source on a target). The k = 0 term is left out:
zero net force per box (a capsule's membrane load sums to zero), Hasimoto's convention.

Evaluation. Real space: kernels/ewald.py, sources within rc of each target and of its images, by
HashGrid queries on the device. Fourier space: the non-uniform FFT (FINUFFT, Barnett, Magland & af
Klinteberg 2019; the optional extra `periodic`) in the lattice's fractional coordinates s (x = s A):
k . x = 2 pi n . s for k = 2 pi n A^-T, so a type-1 transform gives F(n) = sum_j q_j exp(-2 pi i n . s_j)
on a box of integer n, each mode is multiplied by S^F(k(n)) / V, and a type-2 transform evaluates the
sum at the targets. One tolerance sets everything: xi = sqrt(-ln tol) / rc, the Fourier cutoff
k_max = 2 xi sqrt(-ln tol) (both truncation errors ~ tol), |n_i| <= k_max |a_i| / (2 pi), and the
NUFFT's own tolerance.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from .errors import SceneError
from .kernels import common
from .kernels import ewald as kew


def _finufft():
    try:
        import finufft
    except ImportError:
        raise SceneError('domain.type = "periodic" needs FINUFFT for the Fourier part of the Ewald sum: '
                         'pip install "warpcapsule[periodic]" (or pip install finufft)') from None
    return finufft


class Lattice:
    """The sheared lattice: rows of A the lattice vectors; `offset` dx = gamma Ly, reduced."""

    def __init__(self, box, offset: float = 0.0):
        self.box = tuple(float(v) for v in box)
        Lx, Ly, Lz = self.box
        self.offset = float(offset - Lx * math.floor(offset / Lx + 0.5))
        self.A = np.array([[Lx, 0.0, 0.0], [self.offset, Ly, 0.0], [0.0, 0.0, Lz]])
        self.A_inv = np.linalg.inv(self.A)
        self.B = self.A_inv.T  # rows b_i: a_i . b_j = delta_ij
        self.volume = Lx * Ly * Lz
        self.widths = 1.0 / np.linalg.norm(self.B, axis=1)  # distances between opposite faces

    @classmethod
    def at_strain(cls, box, strain: float) -> "Lattice":
        return cls(box, strain * box[1])

    def shift_vectors(self, rc: float) -> np.ndarray:
        """The integer lattice vectors n (as reals) whose image shifts n A can bring a wrapped source
        within rc of a wrapped target."""
        m = [int(math.floor(1.0 + rc / w)) for w in self.widths]
        return np.stack(np.meshgrid(*[np.arange(-k, k + 1) for k in m], indexing="ij"), -1).reshape(-1, 3).astype(float)


def parameters(tol: float, rc: float):
    """xi and k_max of a tolerance at the real-space cutoff rc."""
    if not 0 < tol < 1:
        raise SceneError(f"domain.ewald_tol = {tol!r}: must lie in (0, 1)")
    s = math.sqrt(-math.log(tol))
    xi = s / rc
    return xi, 2.0 * xi * s


class Ewald:
    """The periodic Stokeslet sum, arrays allocated once for n_targets and n_sources.

    rc: the real-space cutoff (default: about 200 sources within it at the mean source density, at most
    half the smallest face distance). `evaluate(xt, xs, q, out)` writes out = far (see the module
    docstring); `count` holds the real-space pairs per target of the last evaluation."""

    # the default cutoff's mean number of sources: the cost balance measured at 16k sources on the CPU
    # (one evaluation at tol 1e-8: 2.27, 0.88, 0.67, 0.81 s with 60, 120, 240, 480; 1e-6: 0.87, 0.50,
    # 0.49, 0.64 s), the real space's 27 image queries per node costing more than its pairs there
    NEIGHBOURS = 200.0

    def __init__(self, device, scalar, n_targets: int, n_sources: int, box, tol: float = 1e-8,
                 rc: float | None = None, strain: float = 0.0, pool=None):
        """pool: CPU threads for the real-space launch (warpcapsule/threads.py; FINUFFT threads itself)."""
        self.finufft = _finufft()
        self.device, self.scalar, self.pool = device, scalar, pool
        self.T = common.build(scalar).types
        self.k = kew.build(scalar)
        self.box = tuple(float(v) for v in box)
        self.tol = float(tol)
        lat = Lattice.at_strain(self.box, strain)
        if rc is None:
            rho = n_sources / lat.volume
            rc = min((self.NEIGHBOURS / (rho * 4.0 * math.pi / 3.0)) ** (1.0 / 3.0), 0.5 * lat.widths.min())
        self.rc = float(rc)
        self.xi, self.kmax = parameters(self.tol, self.rc)
        z = lambda dt, n: wp.zeros(n, dtype=dt, device=device)  # noqa: E731
        vec3 = self.T.vec3
        self.frac_t, self.y_t, self.frac_s, self.y_s = z(vec3, n_targets), z(vec3, n_targets), z(vec3, n_sources), z(vec3, n_sources)
        self.u_real, self.count = z(vec3, n_targets), z(wp.int32, n_targets)
        self.u_four = z(vec3, n_targets)
        ncell = max(8, min(128, int(round((n_sources / 4.0) ** (1.0 / 3.0)))))
        try:
            self.grid = wp.HashGrid(ncell, ncell, ncell, device=device, dtype=scalar)
        except TypeError:  # a Warp whose hash grids are fp32 only
            raise SceneError(f'domain.type = "periodic": this Warp ({wp.config.version}) has no {scalar.__name__} '
                             "HashGrid; upgrade warp-lang (or run --precision fp32)") from None
        self.set_strain(strain)

    def set_strain(self, strain: float):
        """Shear the lattice to the accumulated strain (Lees-Edwards); precomputes the Fourier multipliers."""
        self.lattice = lat = Lattice.at_strain(self.box, strain)
        n = lat.shift_vectors(self.rc)
        self.shifts = wp.array(n @ lat.A, dtype=self.T.vec3, device=self.device)
        self.shift_n = wp.array(n, dtype=self.T.vec3, device=self.device)
        self.widths = self.T.vec3(*lat.widths)
        self.a_mat = self.T.mat33(*lat.A.ravel())
        self.a_inv = self.T.mat33(*lat.A_inv.ravel())
        nmax = [int(math.ceil(self.kmax * np.linalg.norm(a) / (2 * math.pi))) for a in lat.A]
        self.n_modes = tuple(2 * m + 1 for m in nmax)
        n1, n2, n3 = (np.arange(-(N // 2), (N - 1) // 2 + 1) for N in self.n_modes)
        # k = 2 pi (n1 b1 + n2 b2 + n3 b3), broadcast from the three axes (this runs at every stage: no
        # (N1, N2, N3, 3) integer grid and matrix product; half the time of that at 83 x 93 x 83 modes)
        k = 2 * math.pi * (n1[:, None, None, None] * lat.B[0] + n2[None, :, None, None] * lat.B[1]
                           + n3[None, None, :, None] * lat.B[2])
        k2 = np.einsum("...c,...c->...", k, k)
        zero = k2 == 0
        k2[zero] = 1.0
        factor = 8 * math.pi * (1.0 / k2 + 0.25 / self.xi ** 2) * np.exp(-0.25 * k2 / self.xi ** 2) / lat.volume
        factor[zero | (k2 > self.kmax ** 2)] = 0.0
        k /= np.sqrt(k2)[..., None]
        self.k_hat = k
        self.factor = factor

    def real_space(self, xt, xs, q, out):
        k = self.k
        kew.launch_wrap(k, xs, self.a_inv, self.a_mat, self.frac_s, self.y_s)
        kew.launch_wrap(k, xt, self.a_inv, self.a_mat, self.frac_t, self.y_t)
        self.grid.build(self.y_s, self.rc)
        kew.launch_real_space(k, self.grid.id, self.y_t, self.frac_t, self.y_s, q, self.shifts, self.shift_n, self.widths,
                              self.scalar(self.xi), self.scalar(self.rc), out, self.count, self.pool)

    def fourier(self, q) -> np.ndarray:
        """The Fourier part at the targets (host arrays; frac_* from the last real_space call)."""
        # into [-pi, pi): a phase per mode, the same for sources and targets; one contiguous row per axis
        fs = np.ascontiguousarray(2 * math.pi * (self.frac_s.numpy().astype(np.float64).T - 0.5))
        ft = np.ascontiguousarray(2 * math.pi * (self.frac_t.numpy().astype(np.float64).T - 0.5))
        eps = max(self.tol, 1e-14)
        c = np.ascontiguousarray(q.numpy().astype(np.float64).T).astype(np.complex128)
        F = self.finufft.nufft3d1(fs[0], fs[1], fs[2], c, n_modes=self.n_modes, eps=eps, isign=-1)
        kh = self.k_hat
        kF = np.einsum("...c,c...->...", kh, F)
        U = self.factor[None] * (F - np.moveaxis(kh, -1, 0) * kF[None])
        u = self.finufft.nufft3d2(ft[0], ft[1], ft[2], np.ascontiguousarray(U), eps=eps, isign=1)
        return np.ascontiguousarray(u.real.T)

    def evaluate(self, xt, xs, q, out):
        """out = sum_j S_per(x_i - y_j) . q_j (a source on a target contributes its smooth part only)."""
        self.real_space(xt, xs, q, out)
        self.u_four.assign(self.fourier(q).astype(np.float64 if self.scalar == wp.float64 else np.float32))
        kew.launch_add_scaled(self.k, self.u_four, self.scalar(1.0), out)
        return out

    def self_term(self) -> float:
        """S^F(0) = 4 xi / sqrt(pi) (times I): subtract it times q_i where a target is its own source."""
        return 4.0 * self.xi / math.sqrt(math.pi)
