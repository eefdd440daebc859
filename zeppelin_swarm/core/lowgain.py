"""Low-gain design of Section 3: ARE (4), regulator equations (3), Assumptions 2-4.

Every solution is verified by its residual before use, and every violated assumption raises
:class:`~zeppelin_swarm.errors.AssumptionError` naming the follower and the assumption.
"""
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import AssumptionError

__all__ = ['FollowerDesign', 'design_follower', 'solve_are', 'are_residual', 'solve_regulator',
           'regulator_residual', 'check_stabilizable', 'check_follower_spectrum',
           'check_leader_spectrum', 'leader_demand', 'demand_margins', 'HOLD_MARGIN',
           'HoldTarget', 'hold_regulator', 'hold_target',
           'RESIDUAL_TOL']

RESIDUAL_TOL = 1e-8
"""Relative residual accepted for (3) and (4)."""

_EIG_TOL = 1e-9


def _who(follower):
    return f'follower {follower}: ' if follower is not None else ''


def check_stabilizable(A, B, follower=None):
    """Assumption 3, first half: (A, B) stabilizable (PBH rank test on Re lambda >= 0)."""
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    n = A.shape[0]
    for lam in np.linalg.eigvals(A):
        if lam.real >= -_EIG_TOL:
            pbh = np.hstack([A - lam * np.eye(n), B])
            if np.linalg.matrix_rank(pbh, tol=1e-9 * max(1.0, np.abs(pbh).max())) < n:
                raise AssumptionError(
                    f'{_who(follower)}(A, B) is not stabilizable: the mode at eigenvalue '
                    f'{_fmt(lam)} is not reachable from B (Assumption 3)')


def check_follower_spectrum(A, follower=None):
    """Assumption 3, second half: no eigenvalue of A with positive real part."""
    lam = np.linalg.eigvals(np.atleast_2d(A))
    bad = lam[lam.real > _EIG_TOL * max(1.0, np.abs(lam).max())]
    if bad.size:
        raise AssumptionError(
            f'{_who(follower)}A has an eigenvalue {_fmt(bad[np.argmax(bad.real)])} with positive '
            'real part; low-gain design needs all eigenvalues in the closed left half-plane '
            '(Assumption 3)')


def solve_are(A, B, eps, follower=None):
    """P(eps) of the parametric ARE (4): ``A^T P + P A - 2 P B B^T P = -eps I``.

    Solved as the standard CARE with ``Q = eps I`` and ``R = I / 2``, then verified by its
    relative residual (:data:`RESIDUAL_TOL`) and positive definiteness.

    Parameters
    ----------
    A : (n, n) array
    B : (n, q) array
    eps : float in (0, 1]
        Low-gain parameter.
    follower : int, optional
        Named in error messages.

    Returns
    -------
    P : (n, n) symmetric positive-definite array
    """
    A, B = np.atleast_2d(np.asarray(A, float)), np.atleast_2d(np.asarray(B, float))
    if not eps > 0:
        raise AssumptionError(f'{_who(follower)}epsilon must be positive, got {eps!r}')
    check_stabilizable(A, B, follower)
    n, q = B.shape
    try:
        P = sla.solve_continuous_are(A, B, eps * np.eye(n), 0.5 * np.eye(q))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise AssumptionError(f'{_who(follower)}ARE (4) has no stabilizing solution for '
                              f'eps = {eps:g} ({exc})') from None
    P = 0.5 * (P + P.T)
    res = are_residual(A, B, P, eps)
    if not res <= RESIDUAL_TOL:
        raise AssumptionError(f'{_who(follower)}ARE (4) solution rejected: relative residual '
                              f'{res:.3g} > {RESIDUAL_TOL:g} (eps = {eps:g})')
    if np.linalg.eigvalsh(P).min() <= 0:
        raise AssumptionError(f'{_who(follower)}ARE (4) solution is not positive definite '
                              f'(eps = {eps:g})')
    return P


def are_residual(A, B, P, eps):
    """Relative residual of (4): ``|A^T P + P A - 2 P B B^T P + eps I| / (eps + |A^T P| ...)``."""
    A, B, P = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, P))
    terms = (A.T @ P, P @ A, 2 * P @ B @ B.T @ P, eps * np.eye(A.shape[0]))
    res = terms[0] + terms[1] - terms[2] + terms[3]
    scale = sum(np.linalg.norm(t) for t in terms)
    return float(np.linalg.norm(res) / scale)


def solve_regulator(A, B, C, W, S, Q, follower=None):
    """(Pi, Gamma) of the regulator equations (3) (Assumption 2).

    ``Pi S = A Pi + B Gamma + W`` and ``C Pi + Q = 0``, solved as one linear system in
    ``(vec Pi, vec Gamma)`` by least squares (minimum norm when not unique) and accepted only
    when the relative residual is below :data:`RESIDUAL_TOL`.

    Returns
    -------
    Pi : (n, s) array
    Gamma : (q, s) array

    Raises
    ------
    AssumptionError
        No solution (the message carries the residual).
    """
    A, B, C, W, S, Q = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, W, S, Q))
    n, q = B.shape
    s = S.shape[0]
    m = C.shape[0]
    I_s = np.eye(s)
    # column-major vec: vec(X Y Z) = (Z^T kron X) vec(Y)
    top = np.hstack([np.kron(S.T, np.eye(n)) - np.kron(I_s, A), -np.kron(I_s, B)])
    bottom = np.hstack([np.kron(I_s, C), np.zeros((m * s, q * s))])
    lhs = np.vstack([top, bottom])
    rhs = np.concatenate([W.flatten(order='F'), -Q.flatten(order='F')])
    sol = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    Pi = sol[:n * s].reshape((n, s), order='F')
    Gamma = sol[n * s:].reshape((q, s), order='F')
    res = regulator_residual(A, B, C, W, S, Q, Pi, Gamma)
    if not res <= RESIDUAL_TOL:
        raise AssumptionError(f'{_who(follower)}regulator equations (3) have no solution '
                              f'(Assumption 2): least-squares relative residual {res:.3g}')
    return Pi, Gamma


def regulator_residual(A, B, C, W, S, Q, Pi, Gamma):
    """Relative residual of (3): both equations stacked, over the size of their terms."""
    r1 = Pi @ S - A @ Pi - B @ Gamma - W
    r2 = C @ Pi + Q
    scale = 1.0 + sum(np.linalg.norm(t) for t in (Pi @ S, A @ Pi, B @ Gamma, W, C @ Pi, Q))
    return float(np.hypot(np.linalg.norm(r1), np.linalg.norm(r2)) / scale)


def leader_demand(Gamma, S):
    """The generalised actuator demand map ``H = [Gamma; Gamma S]`` of Assumption 4, (2q, s)."""
    return np.vstack([Gamma, Gamma @ S])


def check_leader_spectrum(S, w0=None, demands=(), followers=()):
    """Remark 1: where Assumption 4 cannot hold because of the spectrum of S.

    An eigenvalue of S with positive real part is refused. A non-semisimple eigenvalue on the
    imaginary axis makes ``w`` grow polynomially; it is refused when the growing modes, excited
    from ``w0``, reach a follower's demand ``Gamma_i w`` or ``Gamma_i S w`` (the only way the
    leader enters the closed loop (8)-(9)). This keeps the paper's own UAV leader (18), whose S
    is nilpotent, usable with a constant-acceleration leader (``j0 = 0``), as in Section 5.

    Parameters
    ----------
    S : (s, s) array
    w0 : (s,) array, optional
        Leader initial state; without it any non-semisimple imaginary-axis eigenvalue is refused.
    demands : sequence of (2 q_i, s) arrays
        :func:`leader_demand` per follower.
    followers : sequence of int
        Follower ids, for messages.
    """
    S = np.atleast_2d(np.asarray(S, float))
    lam = np.linalg.eigvals(S)
    scale = max(1.0, np.abs(lam).max())
    if np.any(lam.real > _EIG_TOL * scale):
        worst = lam[np.argmax(lam.real)]
        raise AssumptionError(f'leader: S has an eigenvalue {_fmt(worst)} with positive real '
                              'part, so w grows without bound and Assumption 4 cannot hold')
    if w0 is None:
        bad = _defective_axis_eigs(S)
        if bad:
            raise AssumptionError(f'leader: S has a non-semisimple eigenvalue {_fmt(bad[0])} on '
                                  'the imaginary axis, so Assumption 4 cannot hold')
        return
    basis = _krylov_basis(S, np.asarray(w0, float))
    for H, fid in zip(demands, followers):
        if basis.shape[1] == 0:
            break
        S_m = _observable_part(basis.T @ S @ basis, H @ basis)
        bad = _defective_axis_eigs(S_m)
        if bad:
            raise AssumptionError(
                f'follower {fid}: the leader demand Gamma w, Gamma S w grows without bound from '
                f'w0 (S has a non-semisimple eigenvalue {_fmt(bad[0])} on the imaginary axis '
                'that w0 excites), so Assumption 4 cannot hold')


def demand_margins(H, q, w_traj, p, r):
    """Assumption 4 margins over a leader trajectory.

    Parameters
    ----------
    H : (2 q, s) array
        :func:`leader_demand`.
    q : int
        Number of actuator channels.
    w_traj : (T, s) array
        Leader states over the run.
    p, r : float or (q,) array
        Position and rate limits.

    Returns
    -------
    delta_p, delta_r : float
        ``min(p - |Gamma w|_inf)`` and ``min(r - |Gamma S w|_inf)`` over the run; both must be
        positive.
    """
    z = np.abs(np.asarray(w_traj) @ H.T)
    return float(np.min(p - z[:, :q])), float(np.min(r - z[:, q:]))


HOLD_MARGIN = 0.9
"""A hold keeps its equilibrium actuator within this fraction of ``p`` (Assumption 4, strictly)."""


@dataclass(frozen=True, eq=False)
class HoldTarget:
    """Where a follower in hold mode settles: output ``y`` at the equilibrium ``(x, s)``.

    ``A x + B s = 0`` (plant (2) at rest with sigma_p(s) = s), ``C x = y``; ``moved`` when
    ``y`` is not the output where the hold began, because keeping that one needs an actuator
    beyond ``HOLD_MARGIN p`` (the nearest output on the ray to 0 that needs no more).
    """
    y: np.ndarray
    x: np.ndarray
    s: np.ndarray
    y_began: np.ndarray
    moved: bool = False


def hold_regulator(design):
    """(Pi0, Gamma0): the regulator equations (3) for a constant leader ``y_0 = y``.

    With ``S = 0`` (m x m), ``Q = -I`` and no disturbance, (3) reads ``A Pi0 + B Gamma0 = 0``,
    ``C Pi0 = I``: for any output value y, ``x = Pi0 y``, ``s = Gamma0 y`` is an equilibrium of
    (2) with output y (minimum-norm solution when not unique).

    Raises
    ------
    AssumptionError
        The follower cannot keep its output at an arbitrary constant value (a transmission zero
        at s = 0): it has no hold mode.
    """
    d = design
    m = d.C.shape[0]
    try:
        return solve_regulator(d.A, d.B, d.C, np.zeros((d.n, m)), np.zeros((m, m)),
                               -np.eye(m), d.id)
    except AssumptionError:
        raise AssumptionError(
            f'follower {d.id}: no hold mode: no equilibrium A x + B s = 0 keeps the output C x '
            'at a given value (A Pi0 + B Gamma0 = 0, C Pi0 = I, the regulator equations (3) for '
            'a constant leader, have no solution), so this model cannot stop where it is') from None


def hold_target(design, x, regulator=None):
    """The :class:`HoldTarget` of a follower whose hold begins at plant state ``x``.

    The output is kept where it is, ``y = C x``, at the equilibrium ``(Pi0 y, Gamma0 y)`` of
    :func:`hold_regulator` (passed as ``regulator`` to avoid re-solving); when that needs
    ``|Gamma0 y|_inf > HOLD_MARGIN p`` (an oscillator held far from its spring's rest), ``y``
    is scaled toward 0 until it does not, and ``moved`` is set.
    """
    d = design
    Pi0, Gamma0 = hold_regulator(d) if regulator is None else regulator
    y0 = d.C @ np.asarray(x, float)
    y = y0.copy()
    need = float(np.abs(Gamma0 @ y).max()) if Gamma0.size else 0.0
    if need > HOLD_MARGIN * d.p:
        y = y * (HOLD_MARGIN * d.p / need)
    return HoldTarget(y=y, x=Pi0 @ y, s=Gamma0 @ y, y_began=y0,
                      moved=bool(need > HOLD_MARGIN * d.p))


@dataclass(frozen=True, eq=False)
class FollowerDesign:
    """Everything law (6) needs for follower i (built by :func:`design_follower`).

    Attributes
    ----------
    A, B, C, W : arrays (n, n), (n, q), (m, n), (n, s)
        Follower model (2).
    P : (n, n) array
        Solution of (4) at ``eps``.
    Pi, Gamma : (n, s), (q, s) arrays
        Solution of (3).
    eps : float
        Low-gain parameter.
    p, r : float
        Actuator position and rate limits of (2).
    S, Q : (s, s), (m, s) arrays
        Leader model (1).
    id : int
        Follower id (1..N).
    """
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    W: np.ndarray
    P: np.ndarray
    Pi: np.ndarray
    Gamma: np.ndarray
    eps: float
    p: float
    r: float
    S: np.ndarray = None
    Q: np.ndarray = None
    id: int = 0

    @property
    def n(self):
        return self.A.shape[0]

    @property
    def q(self):
        return self.B.shape[1]

    def with_eps(self, eps):
        """The same follower redesigned at another eps (only P changes)."""
        P = solve_are(self.A, self.B, eps, self.id)
        fields = {k: getattr(self, k) for k in self.__dataclass_fields__}
        fields.update(P=P, eps=float(eps))
        return FollowerDesign(**fields)


def design_follower(A, B, C, W, S, Q, eps, p, r, id=0):
    """Check Assumptions 2-3 for one follower and build its :class:`FollowerDesign`.

    Parameters
    ----------
    A, B, C, W : (n, n), (n, q), (m, n), (n, s) arrays
        Follower (2); ``W`` may be None (zeros).
    S, Q : (s, s), (m, s) arrays
        Leader (1).
    eps : float
        Low-gain parameter of (4), (6).
    p, r : float
        Actuator position and rate limits (positive).
    id : int
        Follower id, named in every error.
    """
    A, B, C, S, Q = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, S, Q))
    n, q, s, m = A.shape[0], B.shape[1], S.shape[0], Q.shape[0]
    W = np.zeros((n, s)) if W is None else np.atleast_2d(np.asarray(W, float))
    for name, mat, shape in (('A', A, (n, n)), ('B', B, (n, q)), ('C', C, (m, n)),
                             ('W', W, (n, s)), ('S', S, (s, s)), ('Q', Q, (m, s))):
        if mat.shape != shape:
            raise ValueError(f'follower {id}: {name} has shape {mat.shape}, expected {shape}')
    if not (p > 0 and r > 0):
        raise AssumptionError(f'follower {id}: actuator limits p and r must be positive, got '
                              f'p = {p!r}, r = {r!r}')
    check_follower_spectrum(A, id)
    check_stabilizable(A, B, id)
    Pi, Gamma = solve_regulator(A, B, C, W, S, Q, id)
    P = solve_are(A, B, eps, id)
    for mat in (A, B, C, W, P, Pi, Gamma, S, Q):
        mat.setflags(write=False)
    return FollowerDesign(A=A, B=B, C=C, W=W, P=P, Pi=Pi, Gamma=Gamma, eps=float(eps),
                          p=float(p), r=float(r), S=S, Q=Q, id=int(id))


# -- helpers -----------------------------------------------------------------------------------
def _fmt(lam):
    lam = complex(lam)
    return f'{lam.real:.4g}' if abs(lam.imag) < 1e-12 else f'{lam.real:.4g}{lam.imag:+.4g}j'


def _krylov_basis(S, w0, tol=1e-10):
    """Orthonormal basis of span{w0, S w0, S^2 w0, ...} (the states w(t) can visit)."""
    cols = []
    v = w0.copy()
    scale = max(1.0, np.linalg.norm(w0))
    for _ in range(S.shape[0]):
        for c in cols:
            v = v - (c @ v) * c
        nv = np.linalg.norm(v)
        if nv <= tol * scale:
            break
        cols.append(v / nv)
        v = S @ cols[-1]
        scale = max(scale, np.linalg.norm(v))
    return np.array(cols).T.reshape(S.shape[0], len(cols))


def _observable_part(S_k, H_k, tol=1e-9):
    """S restricted to the quotient by the unobservable subspace of (S_k, H_k)."""
    k = S_k.shape[0]
    blocks, M = [], H_k
    for _ in range(k):
        blocks.append(M)
        M = M @ S_k
    obs = np.vstack(blocks) if blocks else np.zeros((0, k))
    if obs.size == 0:
        return np.zeros((0, 0))
    u, sv, vt = np.linalg.svd(obs)
    rank = int(np.sum(sv > tol * max(1.0, sv.max() if sv.size else 1.0)))
    U = vt[:rank].T
    return U.T @ S_k @ U


def _defective_axis_eigs(S, tol=1e-7):
    """Eigenvalues on the imaginary axis whose geometric multiplicity is below the algebraic."""
    if S.size == 0:
        return []
    lam = np.linalg.eigvals(S)
    scale = max(1.0, np.abs(lam).max())
    bad, seen = [], []
    for mu in lam:
        if abs(mu.real) > 1e-3 * scale or any(abs(mu - o) < 1e-3 * scale for o in seen):
            continue
        seen.append(mu)
        alg = int(np.sum(np.abs(lam - mu) < 1e-3 * scale))
        M = S - mu * np.eye(S.shape[0])
        geo = S.shape[0] - np.linalg.matrix_rank(M, tol=tol * scale)
        if geo < alg:
            bad.append(mu)
    return bad
