"""The periodic Stokeslet sum by Ewald splitting on a sheared lattice (issue 17).

    far_i = sum_j S_per(x_i - y_j) . q_j,    S_per(r) = sum_n S(r + n A)  (Hasimoto 1959)

for targets x_i and point sources y_j of strength q_j (units as the free-space far field,
components/far_field.py: u = far / (8 pi mu)). The lattice vectors are the rows of
A = [[Lx, 0, 0], [dx, Ly, 0], [0, 0, Lz]]: a box sheared by the accumulated strain, dx = gamma Ly
reduced to [-Lx/2, Lx/2) (Lees & Edwards 1972: the lattice at gamma + Lx/Ly is the same lattice).

Derivation of the split. S = (grad grad - I lap) h with h = -r, whose transform is 8 pi / k^4. Split
it as 8 pi / k^4 = h^F + h^R with h^F = 8 pi / k^4 (1 + k^2 / 4 xi^2) exp(-k^2 / 4 xi^2) (Hasimoto's). With
the transforms of erf(xi r) / r (4 pi exp(-k^2/4xi^2) / k^2) and of its radial Poisson solution,
dh^F/dr = -erf(xi r), so dh^R/dr = -erfc(xi r) and d2h^R/dr2 = (2 xi / sqrt(pi)) exp(-xi^2 r^2); for a
radial h, (I lap - grad grad) h = (h'' + h'/r) I - (h'' - h'/r) r r / r^2, hence (with the sign of h)
  S^R(r) = (erfc(xi r)/r - (2 xi/sqrt(pi)) e^{-xi^2 r^2}) I + (erfc(xi r)/r + (2 xi/sqrt(pi)) e^{-xi^2 r^2}) r r / r^2,
  S^F(k) = 8 pi (I - k k / k^2)(1/k^2 + 1/(4 xi^2)) exp(-k^2 / 4 xi^2),
S^F(r -> 0) = 4 xi / sqrt(pi) I (the self term of a source on a target). The k = 0 term is left out:
zero net force per box (a capsule's membrane load sums to zero), Hasimoto's convention.

Evaluation. Real space: kernels/ewald.py, sources within rc of each target and of its images, by
HashGrid queries on the device. Fourier space, `fourier = "finufft"`: the non-uniform FFT (FINUFFT,
Barnett, Magland & af Klinteberg 2019; the optional extra `periodic`; on the host) in the lattice's
fractional coordinates s (x = s A): k . x = 2 pi n . s for k = 2 pi n A^-T, so a type-1 transform gives
F(n) = sum_j q_j exp(-2 pi i n . s_j) on a box of integer n, each mode is multiplied by S^F(k(n)) / V,
and a type-2 transform evaluates the sum at the targets. One tolerance sets everything:
xi = sqrt(-ln tol) / rc, the Fourier cutoff k_max = 2 xi sqrt(-ln tol) (both truncation errors ~ tol),
|n_i| <= k_max |a_i| / (2 pi), and the NUFFT's own tolerance.

`fourier = "spectral"`: the spectral Ewald method (Lindbo & Tornberg 2010), every pass on the run's
device: the sources spread onto a uniform grid of the sheared cell with a Gaussian window
g(r) = (2 pi sigma^2)^(-3/2) exp(-r^2 / 2 sigma^2) (transform g^(k) = exp(-sigma^2 k^2 / 2)), a real FFT
(scipy.fft on the CPU, torch.fft, i.e. cuFFT, on a GPU, on Warp's stream without a copy), each mode
multiplied by V S^F(k) / g^(k)^2 (no V left: the 1 / V of the sum over modes is S^F's, and the
spread's M/V against the gather's V/M and the inverse FFT's 1/M leave none), the inverse FFT, and the
same window gathered at the targets times the cell volume V / (M1 M2 M3). Its parameters, from the
same tolerance (L = -ln tol): sigma^2 = eta / (4 xi^2) with eta = 1/2, so V S^F / g^2 keeps the factor
exp(-(1 - eta) k^2 / 4 xi^2). An aliased pair of modes k, k + K leaves exp(-((1 - eta/2) k^2 +
(eta/2)(k + K)^2) / 4 xi^2), at most exp(-eta (2 - eta) K^2 / (16 xi^2)) over k, and this is at most tol
for |K| >= beta k_max with beta^2 = 4 / (eta (2 - eta)), beta = 2.31. The aliases are K = 2 pi (m1 M1 b1
+ m2 M2 b2 + m3 M3 b3); only b1 = (1/Lx, -dx/(Lx Ly), 0) has an x part and b3 is the only z part, so
|K| >= 2 pi M1 / Lx for m1 != 0, >= 2 pi M3 / Lz for m3 != 0, and >= 2 pi M2 / Ly otherwise, at any
strain: M_i >= beta k_max L_i / (2 pi). Also M_i >= 2 k_max |a_i| / (2 pi) + 1 with |a_2| up to
hypot(Ly, Lx / 2), so every mode |k| <= k_max (|n_i| <= k_max |a_i| / 2 pi) is on the grid at any
strain; the sizes are fixed. The window is truncated where it falls to tol, at radius sigma sqrt(2 L):
an index box of half-width p_i = ceil(sigma sqrt(2 L) M_i / w_i) + 1 (w_i the face distances at the
current strain; recomputed with it).
"""

from __future__ import annotations

import contextlib
import importlib.util
import math

import numpy as np
import scipy.fft as sfft
import warp as wp

from .errors import SceneError
from .kernels import common
from .kernels import ewald as kew


FOURIER = ("auto", "finufft", "spectral")
FFTS = ("scipy", "torch")  # the spectral part's FFT: scipy.fft (host arrays) or torch.fft (views of Warp's arrays)
ETA = 0.5  # the spectral Ewald window's share of the Gaussian exp(-k^2 / 4 xi^2): sigma^2 = ETA / (4 xi^2)
BETA = math.sqrt(4.0 / (ETA * (2.0 - ETA)))  # the grid's alias spacing over k_max (module docstring)


def fourier_package(fourier: str, device) -> str:
    """The package a Fourier part needs on a device: FINUFFT's, or the FFT's of the spectral part
    (PyTorch on a GPU, SciPy on the CPU)."""
    if fourier == "finufft":
        return "finufft"
    return "torch" if wp.get_device(device).is_cuda else "scipy"


def installed(package: str) -> bool:
    return importlib.util.find_spec(package) is not None


def torch_with_cuda() -> bool:
    """Whether PyTorch is installed with CUDA (a CPU build imports but cannot take Warp's GPU arrays)."""
    if not installed("torch"):
        return False
    import torch

    return bool(torch.cuda.is_available())


def fourier_available(fourier: str, cuda: bool) -> bool:
    """Whether a Fourier part can run: FINUFFT installed; the spectral part's FFT, PyTorch with CUDA on a GPU
    (fourier_package), SciPy's on the CPU (always there)."""
    if fourier == "finufft":
        return installed("finufft")
    return torch_with_cuda() if cuda else True


def resolve_fourier(fourier: str, device) -> str:
    """"auto": spectral on a GPU where PyTorch with CUDA is installed (its FFT; no host round trip), else
    FINUFFT where it is installed, else spectral (on the CPU it needs only SciPy)."""
    return _resolve(fourier, wp.get_device(device).is_cuda)


def _resolve(fourier: str, cuda: bool) -> str:
    if fourier not in FOURIER:
        raise SceneError(f"domain.ewald_fourier = {fourier!r}: must be one of {', '.join(repr(v) for v in FOURIER)}")
    if fourier != "auto":
        return fourier
    if cuda and fourier_available("spectral", cuda):
        return "spectral"
    if fourier_available("finufft", cuda):
        return "finufft"
    if cuda:
        raise SceneError('domain.type = "periodic" on a GPU needs PyTorch with CUDA (domain.ewald_fourier = '
                         '"spectral", its FFT) or FINUFFT ("finufft", on the host): pip install torch (a CUDA '
                         'build), or pip install "warpcapsule[periodic]"')
    return "spectral"


def _torch(cuda: bool = False):
    """PyTorch for the spectral part's FFT; on a GPU a CUDA build of it."""
    try:
        import torch
    except ImportError:
        if not cuda:
            raise SceneError("fft = 'torch' (the spectral part's FFT from PyTorch) needs PyTorch: pip install torch, "
                             "or fft = 'scipy'") from None
        raise SceneError('domain.ewald_fourier = "spectral" on a GPU takes its FFT from PyTorch (cuFFT): pip install '
                         'torch, or domain.ewald_fourier = "finufft" (the host NUFFT)') from None
    if cuda and not torch.cuda.is_available():
        raise SceneError(f'domain.ewald_fourier = "spectral" on a GPU takes its FFT from PyTorch (cuFFT), but this '
                         f'PyTorch ({torch.__version__}) has no CUDA: install a CUDA build of torch, or use '
                         f'domain.ewald_fourier = "finufft" (the host NUFFT)')
    return torch


def _finufft():
    try:
        import finufft
    except ImportError:
        raise SceneError('domain.ewald_fourier = "finufft" needs FINUFFT for the Fourier part of the Ewald sum: '
                         'pip install "warpcapsule[periodic]" (or pip install finufft), or use '
                         'domain.ewald_fourier = "spectral" (no extra package on the CPU)') from None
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

    stresslet = False  # StressletEwald: the double layer's multiplier (dl_mult) is kept with the Stokeslet's

    # the default cutoff's mean number of sources: the cost balance measured at 16k sources on the CPU
    # (one evaluation at tol 1e-8: 2.27, 0.88, 0.67, 0.81 s with 60, 120, 240, 480; 1e-6: 0.87, 0.50,
    # 0.49, 0.64 s), the real space's 27 image queries per node costing more than its pairs there
    NEIGHBOURS = 200.0

    def __init__(self, device, scalar, n_targets: int, n_sources: int, box, tol: float = 1e-8,
                 rc: float | None = None, strain: float = 0.0, pool=None, fourier: str = "auto",
                 fft: str | None = None):
        """pool: CPU threads for the real-space launch, the spread and the gather (warpcapsule/threads.py;
        FINUFFT and scipy.fft thread themselves). fourier: FOURIER (module docstring). fft: the spectral
        part's FFT, FFTS; None is PyTorch's on a GPU and SciPy's on the CPU (PyTorch's on the CPU runs the
        GPU's code path, its stream aside: tests/test_ewald.py compares the two)."""
        self.cuda = cuda = wp.get_device(device).is_cuda
        if fft not in (None, *FFTS):
            raise ValueError(f"fft = {fft!r}: must be None or one of {', '.join(repr(v) for v in FFTS)}")
        self.fft = fft or ("torch" if cuda else "scipy")
        self.fourier_method = resolve_fourier(fourier, device)
        if cuda and self.fft == "scipy" and self.fourier_method == "spectral":  # .numpy() of a GPU array is a copy
            raise ValueError(f"fft = 'scipy' works on the host arrays of a CPU run; on {device} it must be None or "
                             "'torch' (PyTorch's FFT on Warp's arrays)")
        self.finufft = _finufft() if self.fourier_method == "finufft" else None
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
        self.count = z(wp.int32, n_targets)
        self.u_four = z(vec3, n_targets) if self.fourier_method == "finufft" else None  # FINUFFT's part, uploaded
        ncell = max(8, min(128, int(round((n_sources / 4.0) ** (1.0 / 3.0)))))
        try:
            self.grid = wp.HashGrid(ncell, ncell, ncell, device=device, dtype=scalar)
        except TypeError:  # a Warp whose hash grids are fp32 only
            raise SceneError(f'domain.type = "periodic": this Warp ({wp.config.version}) has no {scalar.__name__} '
                             "HashGrid; upgrade warp-lang (or run --precision fp32)") from None
        if self.fourier_method == "spectral":
            self._spectral_init()
        self.set_strain(strain)

    def _spectral_init(self):
        """Grid sizes and arrays of the spectral Ewald method, allocated once (module docstring)."""
        Lx, Ly, Lz = self.box
        # the alias bound with the box sides L_i and the largest |a_i| over strains (a_2 sheared by up to Lx / 2):
        # both hold at any strain (module docstring)
        a_max = (Lx, math.hypot(Ly, 0.5 * Lx), Lz)
        m = []
        for L, a in zip(self.box, a_max):
            need = max(BETA * self.kmax * L / (2 * math.pi), 2 * self.kmax * a / (2 * math.pi) + 1)
            m.append(int(sfft.next_fast_len(int(math.ceil(need)), real=True)))
        self.grid_m = tuple(m)
        self.sigma = math.sqrt(ETA) / (2.0 * self.xi)
        self.window_norm = (2 * math.pi * self.sigma ** 2) ** -1.5
        self.cell = Lx * Ly * Lz / float(np.prod(m))
        self.h_grid = wp.zeros((3, *m), dtype=self.scalar, device=self.device)
        self.u_grid = wp.zeros((3, *m), dtype=self.scalar, device=self.device)
        self.m_vec = wp.vec3i(*m)
        # the window's cut radius, and its z table: the z face distance Lz does not change with the strain
        self.window_radius = self.sigma * math.sqrt(-2.0 * math.log(self.tol))
        pz = self._half_width(m[2], Lz)
        tau = np.arange(-pz, pz + 1)
        self.e3 = wp.array(np.exp(-0.5 / self.sigma ** 2 * (tau * Lz / m[2]) ** 2), dtype=self.scalar, device=self.device)
        self.torch = None  # PyTorch (its FFT; the default on a GPU), else NumPy and scipy.fft
        self.torch_stream = None  # Warp's stream, as PyTorch's (a GPU)
        half = (3, m[0], m[1], m[2] // 2 + 1)
        if self.fft == "torch":
            self.torch = torch = _torch(self.cuda)
            self.h_t, self.u_t = wp.to_torch(self.h_grid), wp.to_torch(self.u_grid)  # views, no copies
            # PyTorch's work on the Warp stream of the device (the one current when the sum is built), in order
            # with the Warp launches, its allocations and frees too; on the CPU both run in call order
            if self.cuda:
                self.torch_stream = wp.stream_to_torch(self.device)
            with self._on_stream():
                self.k_hat = torch.empty(half, dtype=self.h_t.dtype, device=self.h_t.device)
                self.mult = torch.empty(half[1:], dtype=self.h_t.dtype, device=self.h_t.device)
        else:
            dt = np.float64 if self.scalar == wp.float64 else np.float32
            self.k_hat, self.mult = np.empty(half, dt), np.empty(half[1:], dt)

    def _on_stream(self):
        """PyTorch's work on Warp's stream (a GPU), or in call order (the CPU, and NumPy's work anywhere)."""
        if self.torch_stream is None:
            return contextlib.nullcontext()
        return self.torch.cuda.stream(self.torch_stream)

    def _half_width(self, M: int, width: float) -> int:
        """The window's index half-width along an axis of M points and face distance `width`."""
        return int(math.ceil(self.window_radius * M / width)) + 1

    def _spectral_multipliers(self, lat):
        """k_hat (3, M1, M2, M3 // 2 + 1) and the multiplier on the real FFT's half grid at the lattice lat,
        computed where the FFT runs (NumPy on the CPU, PyTorch on the GPU: no upload each stage), in fp64
        and stored in the run's precision."""
        M1, M2, M3 = self.grid_m
        if self.torch is not None:
            xp = self.torch
            kw = dict(device=self.h_t.device, dtype=xp.float64)
            n = [xp.fft.fftfreq(M1, 1.0 / M1, **kw), xp.fft.fftfreq(M2, 1.0 / M2, **kw), xp.fft.rfftfreq(M3, 1.0 / M3, **kw)]
        else:
            xp = np
            n = [np.fft.fftfreq(M1, 1.0 / M1), np.fft.fftfreq(M2, 1.0 / M2), np.fft.rfftfreq(M3, 1.0 / M3)]
        B = lat.B
        k = [2 * math.pi * (n[0][:, None, None] * float(B[0, c]) + n[1][None, :, None] * float(B[1, c])
                            + n[2][None, None, :] * float(B[2, c])) for c in range(3)]
        k2 = k[0] ** 2 + k[1] ** 2 + k[2] ** 2
        zero = k2 == 0
        k2 = xp.where(zero, 1.0, k2)
        mult = 8 * math.pi * (1.0 / k2 + 0.25 / self.xi ** 2) * xp.exp(-(1.0 - ETA) * 0.25 * k2 / self.xi ** 2)
        mult = xp.where(zero | (k2 > self.kmax ** 2), 0.0, mult)
        rk = 1.0 / xp.sqrt(k2)
        for c in range(3):  # into the arrays allocated once (a CUDA graph could replay them)
            self.k_hat[c] = k[c] * rk
        self.mult[...] = mult
        if self.stresslet:  # its multiplier: the Stokeslet's times |k|
            self.dl_mult[...] = mult / rk

    def set_strain(self, strain: float):
        """Shear the lattice to the accumulated strain (Lees-Edwards); precomputes the Fourier multipliers."""
        self.lattice = lat = Lattice.at_strain(self.box, strain)
        n = lat.shift_vectors(self.rc)
        self.shifts = wp.array(n @ lat.A, dtype=self.T.vec3, device=self.device)
        self.shift_n = wp.array(n, dtype=self.T.vec3, device=self.device)
        self.widths = self.T.vec3(*lat.widths)
        self.a_mat = self.T.mat33(*lat.A.ravel())
        self.a_inv = self.T.mat33(*lat.A_inv.ravel())
        if self.fourier_method == "spectral":
            self.p_vec = wp.vec3i(*[self._half_width(M, w) for M, w in zip(self.grid_m, lat.widths)])
            with self._on_stream():  # on Warp's stream: the last evaluation may still read the old values
                self._spectral_multipliers(lat)
            return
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
        k_abs = np.sqrt(k2)
        k /= k_abs[..., None]
        self.k_hat = k
        self.factor = factor
        if self.stresslet:  # its multiplier: the Stokeslet's times |k|
            self.dl_mult = factor * k_abs

    def wrap(self, xt, xs):
        """Targets and sources into the primary cell (frac_*, y_*) and the real space's grid over the sources
        (targets that are the sources, xt is xs, are copied, not wrapped again)."""
        k = self.k
        kew.launch_wrap(k, xs, self.a_inv, self.a_mat, self.frac_s, self.y_s)
        if xt is xs:
            wp.copy(self.frac_t, self.frac_s)
            wp.copy(self.y_t, self.y_s)
        else:
            kew.launch_wrap(k, xt, self.a_inv, self.a_mat, self.frac_t, self.y_t)
        self.grid.build(self.y_s, self.rc)

    def real_space(self, xt, xs, q, out):
        k = self.k
        self.wrap(xt, xs)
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

    def spectral(self, q, out):
        """out += the Fourier part at the targets by the spectral Ewald method (frac_* from the last real_space)."""
        k, sc = self.k, self.scalar
        inv_2s2 = sc(0.5 / self.sigma ** 2)
        self.h_grid.zero_()
        kew.launch_spread(k, self.frac_s, q, self.a_mat, self.m_vec, self.p_vec, inv_2s2, sc(self.window_norm), self.e3,
                          self.h_grid, self.pool)
        axes = (1, 2, 3)
        if self.torch is not None:
            torch = self.torch
            with self._on_stream():
                F = torch.fft.rfftn(self.h_t, dim=axes)
                kF = (self.k_hat * F).sum(0)
                for c in range(3):  # F_c <- mult (F_c - k_c (k . F)), in place (F is the largest array)
                    F[c].sub_(self.k_hat[c] * kF).mul_(self.mult)
                self.u_t.copy_(torch.fft.irfftn(F, s=self.grid_m, dim=axes))
        else:
            workers = self.pool.n if self.pool is not None else 1
            F = sfft.rfftn(self.h_grid.numpy(), axes=axes, workers=workers)
            kF = np.einsum("c...,c...->...", self.k_hat, F)
            for c in range(3):
                F[c] -= self.k_hat[c] * kF
                F[c] *= self.mult
            self.u_grid.numpy()[...] = sfft.irfftn(F, s=self.grid_m, axes=axes, workers=workers)
        kew.launch_gather(k, self.frac_t, self.a_mat, self.m_vec, self.p_vec, inv_2s2, sc(self.cell * self.window_norm),
                          self.e3, self.u_grid, out, self.pool)

    def evaluate(self, xt, xs, q, out):
        """out = sum_j S_per(x_i - y_j) . q_j (a source on a target contributes its smooth part only)."""
        self.real_space(xt, xs, q, out)
        if self.fourier_method == "spectral":
            self.spectral(q, out)
            return out
        self.u_four.assign(self.fourier(q).astype(np.float64 if self.scalar == wp.float64 else np.float32))
        kew.launch_add_scaled(self.k, self.u_four, self.scalar(1.0), out)
        return out

    def self_term(self) -> float:
        """S^F(0) = 4 xi / sqrt(pi) (times I): subtract it times q_i where a target is its own source."""
        return 4.0 * self.xi / math.sqrt(math.pi)


def _dl_modes(k, Sd, So, m):
    """The Fourier part's modes of the double layer: -i m (2 S k + k tr S - 2 k (k . S . k)) for the symmetric
    strengths S (diagonal Sd, entries So = (xy, xz, yz)), k the unit wave vectors, m the real multiplier
    (the Stokeslet's times |k|). Elementwise on NumPy or PyTorch arrays; returns the three components."""
    Sk = (Sd[0] * k[0] + So[0] * k[1] + So[1] * k[2], So[0] * k[0] + Sd[1] * k[1] + So[2] * k[2],
          So[1] * k[0] + So[2] * k[1] + Sd[2] * k[2])
    c = Sd[0] + Sd[1] + Sd[2] - 2.0 * (k[0] * Sk[0] + k[1] * Sk[1] + k[2] * Sk[2])
    f = m * -1j
    return [f * (2.0 * Sk[a] + k[a] * c) for a in range(3)]


def _unit_modes(k, v, m):
    """The modes of the matrix M_ab = sum_j T^F_abc v_jc (v = area times normal: a unit density's double
    layer): -i m (v_a k_b + k_a v_b + delta_ab (k . v) - 2 k_a k_b (k . v)); diagonal, then (xy, xz, yz)."""
    f = m * -1j
    vk = k[0] * v[0] + k[1] * v[1] + k[2] * v[2]
    d = [f * (2.0 * v[a] * k[a] + vk - 2.0 * k[a] * k[a] * vk) for a in range(3)]
    o = [f * (v[a] * k[b] + k[a] * v[b] - 2.0 * k[a] * k[b] * vk) for a, b in ((0, 1), (0, 2), (1, 2))]
    return d, o


class StressletEwald(Ewald):
    """The periodic double layer by the same Ewald split (issue 18 in the box; kernels/ewald.py):

        out_i = sum_j (ws_j - wt_i) . T_per(y_j - x_i) . an_j,    T_per(r) = sum_n T(r + n A),

    T_abc(r) = -6 r_a r_b r_c / r^5, an_j the source's area times its normal; with wt = 0 the plain sum.
    Derivation: with g = -h = r (S = (I lap - grad grad) g, the pressure p_b = -d_b lap g),
    T_abc = -delta_ac p_b + d_c S_ab + d_a S_cb = (delta_ab d_c + delta_ac d_b + delta_bc d_a) lap g - 2 d_a d_b d_c g,
    so Hasimoto's split of h splits T: T^F(k) the transform above times (1 + k^2/4 xi^2) exp(-k^2/4 xi^2), fully
    symmetric, and for the radial g^R (dg^R/dr = erfc(xi r)) with S^R = C_d I + C_rr r r, T^R = (C_d'/r + C_rr)
    (delta r + ...) + 2 (C_rr'/r) r r r, which is the A, B of kernels/ewald.py (checked symbolically).

    Its error at the Stokeslet's split, against a tight reference: 0.65-1.44 tol at tol 1e-4 to 1e-8 and up
    to 2.2 tol at 1e-11 (tests/test_periodic_lambda.py; the Stokeslet's 0.27-0.57), growing with s^2 = ln(1 / tol)
    because the multiplier is the Stokeslet's times |k| (k_max r_c = 2 s^2). Splitting it at
    tol / (s^2 / 4) instead measured 0.23-0.81 tol at 1e-4 to 1e-11 but made a lambda != 1 step in the box
    1.6-1.75 times as long (642 nodes, box 4, tol 1e-8: 2121-2300 ms against 1211-1321; the FINUFFT grid
    jumps a size), and tol / (s^2 / 10) 0.51-0.98 tol (FINUFFT; spectral 1.5 at 1e-10) at 1.25-1.3 times; so
    the split is the Stokeslet's and domain.ewald_tol says so: for the double layer below tol, ask for a
    tenth (0.08-0.22 tol measured). The k = 0 mode is left out, as for the Stokeslet: then a unit
    density on closed surfaces gives -8 pi (chi - phi) I, chi the indicator of their insides and phi their
    volume over the box's (tests/test_periodic_lambda.py).

    `prepare(xt, xs)` wraps targets and sources and builds the real space's grid; `unit(an)` the Fourier
    part M_i of a unit density at the targets (the subtraction's share); `apply(wt, ws, an, out)` the sum
    (at the positions, strengths an and M of the last prepare and unit)."""

    stresslet = True

    def __init__(self, device, scalar, n_targets: int, n_sources: int, box, tol: float = 1e-8,
                 rc: float | None = None, strain: float = 0.0, pool=None, fourier: str = "auto",
                 fft: str | None = None):
        self._plans, self._plans_modes, self._points = {}, None, 0  # FINUFFT plans (_plan)
        super().__init__(device, scalar, n_targets, n_sources, box, tol=tol, rc=rc, strain=strain, pool=pool,
                         fourier=fourier, fft=fft)
        z = lambda n: wp.zeros(n, dtype=self.T.vec3, device=device)  # noqa: E731
        self.sd, self.so = z(n_sources), z(n_sources)
        self.md, self.mo, self.four = z(n_targets), z(n_targets), z(n_targets)

    def _spectral_init(self):
        super()._spectral_init()
        m = self.grid_m
        self.h_grid2 = wp.zeros((3, *m), dtype=self.scalar, device=self.device)
        self.u_grid2 = wp.zeros((3, *m), dtype=self.scalar, device=self.device)
        if self.torch is not None:
            self.h_t2, self.u_t2 = wp.to_torch(self.h_grid2), wp.to_torch(self.u_grid2)
            with self._on_stream():
                self.dl_mult = self.torch.empty_like(self.mult)
        else:
            self.dl_mult = np.empty_like(self.mult)

    def prepare(self, xt, xs):
        self.wrap(xt, xs)
        if self.fourier_method == "finufft":  # the NUFFT's points, in [-pi, pi), once per geometry
            self._fs = np.ascontiguousarray(2 * math.pi * (self.frac_s.numpy().astype(np.float64).T - 0.5))
            self._ft = np.ascontiguousarray(2 * math.pi * (self.frac_t.numpy().astype(np.float64).T - 0.5))
            self._points += 1

    def _plan(self, kind: int, n_trans: int):
        """A FINUFFT plan (type 1 at the sources, type 2 at the targets) for n_trans vectors, kept while the mode
        box is unchanged and given the points once per geometry: the GMRES products of one solve share them."""
        if self._plans_modes != self.n_modes:
            self._plans, self._plans_modes = {}, self.n_modes
        key = (kind, n_trans)
        if key not in self._plans:
            self._plans[key] = [self.finufft.Plan(kind, self.n_modes, n_trans=n_trans, eps=max(self.tol, 1e-14),
                                                  isign=-1 if kind == 1 else 1), -1]
        plan = self._plans[key]
        if plan[1] != self._points:
            pts = self._fs if kind == 1 else self._ft
            plan[0].setpts(pts[0], pts[1], pts[2])
            plan[1] = self._points
        return plan[0]

    # --- the Fourier part: spread / transform / multiply / back, for 3 or 6 source and output components
    def _spectral(self, sources, modes, outputs):
        """sources: 1 or 2 vec3 arrays spread into h_grid (and h_grid2); modes(F list of 3-component transforms)
        -> list of 3-component mode arrays, one per output; outputs: vec3 arrays the field is gathered into."""
        k, sc = self.k, self.scalar
        inv_2s2 = sc(0.5 / self.sigma ** 2)
        grids_in = [self.h_grid, self.h_grid2][:len(sources)]
        for q, h in zip(sources, grids_in):
            h.zero_()
            kew.launch_spread(k, self.frac_s, q, self.a_mat, self.m_vec, self.p_vec, inv_2s2, sc(self.window_norm),
                              self.e3, h, self.pool)
        axes = (1, 2, 3)
        grids_out = [self.u_grid, self.u_grid2][:len(outputs)]
        if self.torch is not None:
            torch = self.torch
            with self._on_stream():
                F = [torch.fft.rfftn(t, dim=axes) for t in (self.h_t, self.h_t2)[:len(sources)]]
                for U, t in zip(modes(F, self.dl_mult), (self.u_t, self.u_t2)):
                    t.copy_(torch.fft.irfftn(torch.stack(U), s=self.grid_m, dim=axes))
        else:
            workers = self.pool.n if self.pool is not None else 1
            F = [sfft.rfftn(h.numpy(), axes=axes, workers=workers) for h in grids_in]
            for U, g in zip(modes(F, self.dl_mult), grids_out):
                g.numpy()[...] = sfft.irfftn(np.stack(U), s=self.grid_m, axes=axes, workers=workers)
        for g, out in zip(grids_out, outputs):
            out.zero_()
            kew.launch_gather(k, self.frac_t, self.a_mat, self.m_vec, self.p_vec, inv_2s2, sc(self.cell * self.window_norm),
                              self.e3, g, out, self.pool)

    def _finufft(self, sources, modes, outputs):
        c = np.ascontiguousarray(np.concatenate([q.numpy().astype(np.float64).T for q in sources])).astype(np.complex128)
        F = self._plan(1, c.shape[0]).execute(c)
        F = [F[3 * i:3 * i + 3] for i in range(len(sources))]
        kh = np.moveaxis(self.k_hat, -1, 0)
        U = np.ascontiguousarray(np.concatenate([np.stack(u) for u in modes(F, self.dl_mult, kh)]))
        u = self._plan(2, U.shape[0]).execute(U).real
        dt = np.float64 if self.scalar == wp.float64 else np.float32
        for i, out in enumerate(outputs):
            out.assign(np.ascontiguousarray(u[3 * i:3 * i + 3].T).astype(dt))

    def _fourier(self, sources, modes, outputs):
        if self.fourier_method == "spectral":
            self._spectral(sources, lambda F, m: modes(F, m, self.k_hat), outputs)
        else:
            self._finufft(sources, modes, outputs)

    def unit(self, an):
        """md, mo: the Fourier part of a unit density at the targets, M_i (diagonal, then xy, xz, yz)."""
        self._fourier([an], lambda F, m, kh: _unit_modes(kh, F[0], m), [self.md, self.mo])

    def apply(self, wt, ws, an, out):
        """out = sum_j (ws_j - wt_i) . T_per(y_j - x_i) . an_j (class docstring); `count` the real-space pairs."""
        k = self.k
        kew.launch_dl_real_space(k, self.grid.id, self.y_t, self.frac_t, wt, self.y_s, ws, an, self.shifts, self.shift_n,
                                 self.widths, self.scalar(self.xi), self.scalar(self.rc), out, self.count, self.pool)
        kew.launch_dl_sources(k, ws, an, self.sd, self.so)
        self._fourier([self.sd, self.so], lambda F, m, kh: [_dl_modes(kh, F[0], F[1], m)], [self.four])
        kew.launch_dl_finish(k, self.four, self.md, self.mo, wt, out)
        return out
