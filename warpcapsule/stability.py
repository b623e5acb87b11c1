"""Linear stability of the discrete capsule: eigenvalues of the velocity linearised about a shape at rest.

With the incident flow off, u(x) = Mobility(x) . Load(x); about the unstressed shape (zero load) the
linearisation du = J dx has J = dU/dx, computed here by central finite differences of the velocity
pipeline, one node coordinate at a time. Eigenvalues sigma of J (units k) scale as 1/G; sigma G is in
units E h / (mu a). Physical modes decay (Re sigma < 0); the 6 rigid motions are neutral, and so is
the volume where the volume constraint holds it (7 neutral modes for the default scheme); the l = 2
shape modes approach the relaxation times of the small-deformation theory, tau = -1/(sigma G)
(12.08 and 1.358 mu a / (E h) for the seed's law). A mode with Re sigma > 0 is a numerical instability
that no time step cures.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def fd_jacobian(f, x0: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """d f / d x (central differences, one node coordinate at a time) of f: (n, 3) -> (m,) at x0."""
    J = None
    for j in range(x0.size):
        i, d = divmod(j, 3)
        cols = []
        for s in (1.0, -1.0):
            xp = x0.copy()
            xp[i, d] += s * eps
            cols.append(f(xp))
        col = (cols[0] - cols[1]) / (2 * eps)
        if J is None:
            J = np.zeros((col.size, x0.size))
        J[:, j] = col
    return J


def velocity_function(model):
    """U(x): the flattened node velocities (3n,) at positions x (n, 3), flow off; the device arrays allocated once."""
    vel = model.velocity()
    xa = model.vectors(model.X)
    u = model.zeros(model.types.vec3, model.n_nodes)

    def U(xp):
        xa.assign(xp)
        vel(xa, u, model.flow.zero)
        return u.numpy().astype(np.float64).ravel()

    return U


def linearised_velocity(model, x: np.ndarray | None = None, eps: float = 1e-6) -> np.ndarray:
    """J_ij = d u_i / d x_j (3n x 3n) at positions x (default: the unstressed shape), flow off."""
    x0 = model.X.copy() if x is None else np.asarray(x, dtype=np.float64).copy()
    return fd_jacobian(velocity_function(model), x0, eps)


def the_G(model) -> float:
    """The capsules' one membrane.G: sigma G is in units of E h / (mu a) of one G (the capsules' own G would
    scale their modes differently), so different ones are refused, naming them."""
    Gs = sorted({m.G for m in model.scene.membranes()})
    if len(Gs) > 1:
        from .errors import SceneError

        raise SceneError(f"stability: the capsules have different membrane.G ({', '.join(f'{g:g}' for g in Gs)}); "
                         "the spectrum in units of E h / (mu a) needs one G: give every capsule the same")
    return Gs[0]


@dataclass
class Radius:
    rho_G: float  # the largest |sigma G| found (E h / (mu a)): the spectral radius that limits an explicit step
    eigenvalues: np.ndarray  # the k of largest magnitude, sigma G, by |.| descending
    matvecs: int  # Jacobian-vector products (two velocity evaluations each)
    max_real: float  # the largest Re(sigma G) among them (> 0 would be a growing grid-scale mode)


def spectral_radius(model, x: np.ndarray | None = None, k: int = 6, tol: float = 1e-6, eps: float = 1e-6,
                    ncv: int | None = None, seed: int = 0) -> Radius:
    """The eigenvalues of largest magnitude of the velocity linearised at x (default: the unstressed shape),
    flow off, without forming J: ARPACK (scipy.sparse.linalg.eigs) on the Jacobian-vector product J v =
    (U(x + e v) - U(x - e v)) / (2 e), e = eps / max|v| (the central differences of linearised_velocity,
    along v instead of one coordinate). Two velocity evaluations per product, so it reaches the grids the
    dense Jacobian (6n evaluations, an n^3 eigen-solve) cannot: tests/test_stability.py checks it against
    spectrum()'s largest |sigma G|. sigma G needs one G over the capsules (as spectrum())."""
    from scipy.sparse.linalg import LinearOperator, eigs

    G = the_G(model)
    U = velocity_function(model)
    x0 = model.X.copy() if x is None else np.asarray(x, dtype=np.float64).copy()
    count = [0]

    def jv(v):
        v = np.asarray(v, dtype=np.float64).ravel()
        scale = np.abs(v).max()
        if scale == 0:
            return np.zeros_like(v)
        d = (eps / scale) * v.reshape(x0.shape)
        count[0] += 1
        return (U(x0 + d) - U(x0 - d)) * (scale / (2 * eps)) * G

    n = x0.size
    op = LinearOperator((n, n), matvec=jv, dtype=np.float64)
    v0 = np.random.default_rng(seed).standard_normal(n)
    w = eigs(op, k=k, which="LM", tol=tol, v0=v0, ncv=ncv or min(n - 1, max(2 * k + 1, 40)),
             return_eigenvectors=False)
    w = w[np.argsort(-np.abs(w))]
    return Radius(rho_G=float(np.abs(w).max()), eigenvalues=w, matvecs=count[0], max_real=float(w.real.max()))


@dataclass
class Spectrum:
    eigenvalues: np.ndarray  # sigma * G, sorted by real part, descending
    n_rigid: int
    max_real: float  # largest Re(sigma G) among non-rigid modes
    n_unstable: int
    tau_slow: float  # relaxation times of the two slowest decaying shape modes (mu a / E h)
    tau_next: float
    asymmetry: float


def spectrum(model, tol: float = 1e-6, eps: float = 1e-6) -> Spectrum:
    """Eigen-analysis of the linearised velocity about the unstressed shape.

    Neutral modes (|sigma G| below tol relative to the largest |sigma G|: the rigid motions, and the
    volume under the volume constraint) are counted in n_rigid; the rest is reported. tau_slow/tau_next
    are -1 / Re(sigma G) of the slowest distinct decay rates (radial high-l modes of a membrane
    without bending stiffness decay slowly, so these are not the l = 2 times; see
    scripts/stability_table.py for those)."""
    G = the_G(model)
    J = linearised_velocity(model, eps=eps) * G
    ev = np.linalg.eigvals(J)
    scale = np.abs(ev).max()
    neutral = np.abs(ev) < tol * scale
    rest = ev[~neutral]
    order = np.argsort(-rest.real)
    rest = rest[order]
    unstable = rest.real > tol * scale
    decay = np.sort(-rest.real[rest.real < -tol * scale])
    # distinct decay rates (degenerate multiplets of a sphere) within 1e-3 relative
    distinct = []
    for r in decay:
        if not distinct or r > distinct[-1] * (1 + 1e-3):
            distinct.append(r)
    tau = [1.0 / r for r in distinct[:2]] + [np.nan, np.nan]
    Jn = J / np.abs(J).max()
    asym = np.linalg.norm(Jn - Jn.T) / np.linalg.norm(Jn + Jn.T)
    return Spectrum(eigenvalues=np.concatenate([ev[neutral], rest]), n_rigid=int(neutral.sum()),
                    max_real=float(rest.real.max()) if rest.size else 0.0, n_unstable=int(unstable.sum()),
                    tau_slow=tau[0], tau_next=tau[1], asymmetry=float(asym))


def stiffness(model, eps: float = 1e-6) -> np.ndarray:
    """K_ij = -dF_i/dx_j of the nodal elastic forces at the unstressed shape (energy scheme)."""
    vel = model.velocity()
    if "F" not in vel.forces.outputs:
        raise ValueError(f"stiffness: needs nodal forces (membrane.forces = \"energy\"), not {vel.forces.name!r}")
    xa = model.vectors(model.X)

    def f(xp):
        xa.assign(xp)
        vel.loads(xa)
        return vel.forces.outputs["F"].numpy().astype(np.float64).ravel()

    return -fd_jacobian(f, model.X.copy(), eps)


def l2_relaxation_times(model, J: np.ndarray, overlap: float = 0.9) -> np.ndarray:
    """-1/Re(sigma G) of the decaying eigenmodes of J dominated (projection norm above `overlap`)
    by the l = 2 shape fields of the theory, E.x and (x.E.x) x for the five traceless symmetric E."""
    X = model.X
    n = X / np.linalg.norm(X, axis=1)[:, None]
    basis = []
    for i, j in ((0, 1), (0, 2), (1, 2)):
        E = np.zeros((3, 3))
        E[i, j] = E[j, i] = 1.0
        basis.append(E)
    basis += [np.diag([1.0, -1.0, 0.0]), np.diag([1.0, 1.0, -2.0])]
    B = []
    for E in basis:
        B.append((X @ E).ravel())
        B.append((np.sum((X @ E) * X, 1)[:, None] * n).ravel())
    Q, _ = np.linalg.qr(np.array(B).T)
    return times_in_subspace(J, Q, overlap)


def times_in_subspace(J: np.ndarray, Q: np.ndarray, overlap: float = 0.9) -> np.ndarray:
    """-1/Re(sigma) of the decaying eigenmodes of J whose unit eigenvector has a projection norm above
    `overlap` on the orthonormal columns Q, sorted."""
    w, V = np.linalg.eig(J)
    out = []
    for k in range(len(w)):
        v = np.real(V[:, k])
        v /= np.linalg.norm(v)
        if np.linalg.norm(Q.T @ v) > overlap and w[k].real < 0:
            out.append(-1.0 / w[k].real)
    return np.sort(out)


def mode_basis(X: np.ndarray, l: int, eps: float = 1e-6) -> np.ndarray:
    """Orthonormal columns spanning the degree-l shape fields Y n and grad_s Y (2 (2l + 1) of them) at
    the nodes X of a sphere (grad_s Y by central differences of Y(x / |x|), tangential by construction)."""
    from .analysis import real_harmonics

    def harmonics(x):  # (2l + 1, n)
        return real_harmonics(l, x, l_min=l).T

    n = X / np.linalg.norm(X, axis=1)[:, None]
    Ys = harmonics(X)
    grads = np.zeros(Ys.shape + (3,))
    for d in range(3):
        e = np.zeros(3)
        e[d] = eps
        grads[:, :, d] = (harmonics(X + e) - harmonics(X - e)) / (2 * eps)
    B = [(Y[:, None] * n).ravel() for Y in Ys] + [g.ravel() for g in grads]
    Q, _ = np.linalg.qr(np.array(B).T)
    return Q


def mode_relaxation_times(model, J: np.ndarray, l: int, overlap: float = 0.9) -> np.ndarray:
    """-1/Re(sigma G) of the decaying eigenmodes of J dominated (projection norm above `overlap`) by the
    degree-l fields of `mode_basis` (theory.mode_relaxation_times is their small-deformation value)."""
    return times_in_subspace(J, mode_basis(model.X, l), overlap)
