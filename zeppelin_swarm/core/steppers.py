"""Fixed-step steppers for observer (5), law (6) and the saturated follower (2).

Each comes twice, built from the same precomputed matrices: a per-follower stepper (what one
follower node runs) and a stacked one over all followers. The formulas live once, in
:func:`observer_transition`, :func:`law_gains` and :func:`plant_transition`. The simulator runs
the fused forms, :class:`NetworkObserver` (the whole observer network and the leader as one
linear map per step) and :class:`FollowerBlock` (law and follower for many followers of one
design as dense row-block products, all buffers preallocated).

Discretisation (fixed step ``dt``)
----------------------------------
* Observer (5): follower i's own dynamics ``S - mu d_i I`` (``d_i`` its in-degree) are
  discretised exactly; the neighbour estimates and the leader state are propagated by
  ``e^{S t}`` over the step (see :func:`observer_transition`).
* Leader (1) and latency compensation: ``e^{S tau}`` exactly.
* Follower (2): the command ``u`` is held over the step (a digital controller), so the actuator
  state ramps exactly, ``s+ = s + dt sigma_r(u)``; ``sigma_p(s)`` is interpolated linearly over
  the step (exact unless it reaches the limit inside the step) and ``W w`` follows ``e^{S t}``
  exactly.

Length (~500 lines): each stepper comes as a per-follower and a stacked variant built from
the same precomputed matrices; they stay side by side so that the two cannot drift apart.
"""
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from .lowgain import hold_target

__all__ = ['sigma_p', 'sigma_r', 'propagate', 'observer_transition', 'law_gains',
           'plant_transition', 'dynamics', 'Observer', 'StackedObserver', 'ConsensusLaw',
           'StackedLaw', 'Actuator', 'Plant', 'StackedPlant', 'hold_command', 'NetworkObserver',
           'FollowerBlock']


def sigma_p(s, p):
    """Position saturation of (2): ``sgn(s) min(|s|, p)`` per channel (``p`` scalar or (q,)).

    ``min(max(s, -p), p)``, what ``np.clip`` computes, by the two ufuncs (the same values, NaN
    kept; np.clip's dispatch took 5.5 us of its 6 per call on small arrays, in every plant
    step three times)."""
    return np.minimum(np.maximum(s, np.negative(p)), p)


def sigma_r(u, r):
    """Rate saturation of (2): ``sgn(u) min(|u|, r)`` per channel (as :func:`sigma_p`)."""
    return np.minimum(np.maximum(u, np.negative(r)), r)


def propagate(S, eta, tau):
    """Leader state ``tau`` seconds later by (1): ``e^{S tau} eta`` (tau may be negative).

    Used for latency compensation: an estimate stamped ``t`` is brought to ``t + tau``.
    ``eta`` may be (s,) or (..., s).
    """
    return np.asarray(eta, float) @ sla.expm(np.asarray(S, float) * float(tau)).T


def observer_transition(S, mu, degree, dt):
    """One step of observer (5) for a follower that hears ``degree`` nodes.

    Writing (5) as ``d eta_i/dt = (S - mu d_i I) eta_i + mu v_i`` with the neighbour sum
    ``v_i = sum_j a_ij eta_j + a_i0 w``, the own dynamics are integrated exactly and ``v_i`` is
    taken to move with the leader over the step, ``v_i(t_k + t) = e^{S t} v_i(t_k)`` (exact once
    the estimates agree, so a follower in consensus tracks a moving leader with no lag per hop):
    ``eta_i+ = Phi eta_i + Psi v_i``, ``Phi = e^{-mu d_i dt} e^{S dt}``,
    ``Psi = (1 - e^{-mu d_i dt}) / d_i e^{S dt}`` (zero when ``d_i = 0``).

    Returns
    -------
    Phi, Psi : (s, s) arrays
    """
    E = sla.expm(np.asarray(S, float) * dt)
    decay = np.exp(-mu * degree * dt)
    return decay * E, (E * (1.0 - decay) / degree if degree else np.zeros_like(E))


def law_gains(design):
    """Gains of law (6) written as ``u = -Kx x - s / eps^2 + Keta eta``.

    ``Kx = B^T P / eps^2`` and ``Keta = (B^T P Pi + Gamma) / eps^2 + Gamma S``.

    Returns
    -------
    Kx : (q, n), Keta : (q, s), ks : float (``1 / eps^2``)
    """
    ks = 1.0 / design.eps ** 2
    BtP = design.B.T @ design.P
    Kx = ks * BtP
    Keta = ks * (BtP @ design.Pi + design.Gamma) + design.Gamma @ design.S
    return Kx, Keta, ks


def plant_transition(A, B, W, S, dt):
    """Exact step of ``dx/dt = A x + B v(t) + W w(t)`` with ``v`` linear over the step.

    With ``v(t) = v0 + t rho`` and ``w(t) = e^{S t} w0``:
    ``x+ = Ad x + G0 v0 + G1 rho + Gw w0`` (one matrix exponential of the augmented system).

    Returns
    -------
    Ad (n, n), G0 (n, q), G1 (n, q), Gw (n, s)
    """
    A, B, W, S = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, W, S))
    n, q, s = A.shape[0], B.shape[1], S.shape[0]
    k = n + 2 * q + s
    M = np.zeros((k, k))
    M[:n, :n] = A
    M[:n, n:n + q] = B
    M[:n, n + 2 * q:] = W
    M[n:n + q, n + q:n + 2 * q] = np.eye(q)
    M[n + 2 * q:, n + 2 * q:] = S
    E = sla.expm(M * dt)
    return E[:n, :n], E[:n, n:n + q], E[:n, n + q:n + 2 * q], E[:n, n + 2 * q:]


def dynamics(t, state, u, params):
    """Continuous-time follower (2) in the python-control shape.

    ``state = [x, s, w]`` (n + q + s), ``params`` a :class:`~zeppelin_swarm.core.lowgain.
    FollowerDesign`; returns ``[A x + B sigma_p(s) + W w, sigma_r(u), S w]``.
    """
    d = params
    n, q = d.n, d.q
    x, s, w = state[:n], state[n:n + q], state[n + q:]
    return np.concatenate([d.A @ x + d.B @ sigma_p(s, d.p) + d.W @ w, sigma_r(u, d.r), d.S @ w])


# -- observer (5) ------------------------------------------------------------------------------
class Observer:
    """Observer (5) of one follower at a fixed ``dt``.

    The in-degree is taken at each step from the inputs present (a neighbour whose estimate is
    stale is simply left out), and its transition is computed once per degree and cached.

    Parameters
    ----------
    S : (s, s) array
        Leader matrix of (1).
    mu : float
        Coupling gain of (5).
    dt : float
        Step, s.
    """

    def __init__(self, S, mu, dt):
        self.S = np.asarray(S, float)
        self.mu, self.dt = float(mu), float(dt)
        self._cache = {}
        self.E = self.transition(0)[0]           # e^{S dt}, the prediction with no neighbour

    def transition(self, degree):
        """(Phi, Psi) of :func:`observer_transition` for ``degree`` inputs (cached)."""
        if degree not in self._cache:
            self._cache[degree] = observer_transition(self.S, self.mu, degree, self.dt)
        return self._cache[degree]

    def step(self, eta_i, neighbour_etas=(), leader_w=None):
        """``eta_i`` one step later.

        Parameters
        ----------
        eta_i : (s,) array
        neighbour_etas : sequence of (s,) arrays
            Estimates of the in-neighbours this follower hears (followers only).
        leader_w : (s,) array or None
            The leader state when this follower hears the leader (``a_i0 = 1``).
        """
        inputs = list(neighbour_etas) + ([] if leader_w is None else [leader_w])
        Phi, Psi = self.transition(len(inputs))
        out = Phi @ eta_i
        if inputs:
            out = out + Psi @ np.sum(inputs, axis=0)
        return out

    def predict(self, eta, tau):
        """``e^{S tau} eta`` (latency compensation; see :func:`propagate`)."""
        if tau == self.dt:
            return self.E @ eta
        return propagate(self.S, eta, tau)


class StackedObserver:
    """Observer (5) of all N followers on a :class:`~zeppelin_swarm.core.graph.Graph`.

    The same per-follower transitions as :class:`Observer` (grouped by in-degree), with the
    neighbour sums ``A_ff eta + a_l0 w`` done as one (sparse) product. ``eta`` is (N, s).
    """

    def __init__(self, S, mu, dt, graph):
        self.single = Observer(S, mu, dt)
        self.N = graph.n_followers
        adj = graph.adjacency
        self.A_ff = sp.csr_matrix(adj[1:, 1:])
        self.a_l0 = adj[1:, 0].copy()
        self._leader_rows = np.flatnonzero(self.a_l0)
        degrees = adj[1:].sum(axis=1).astype(int)
        self.groups = []
        for d in np.unique(degrees):
            rows = np.flatnonzero(degrees == d)
            Phi, Psi = self.single.transition(int(d))
            self.groups.append((rows if rows.size < self.N else slice(None), Phi.T.copy(),
                                Psi.T.copy()))

    def step(self, eta, w):
        """All estimates one step later; ``eta`` (N, s), ``w`` (s,) the leader state."""
        v = self.A_ff @ eta
        v[self._leader_rows] += w
        out = np.empty_like(eta)
        for rows, PhiT, PsiT in self.groups:
            out[rows] = eta[rows] @ PhiT + v[rows] @ PsiT
        return out


# -- law (6) -----------------------------------------------------------------------------------
class ConsensusLaw:
    """Law (6) of one follower: ``u = -(B^T P (x - Pi eta) + (s - Gamma eta)) / eps^2 +
    Gamma S eta``, with the gains of :func:`law_gains` precomputed.

    Parameters
    ----------
    design : FollowerDesign
    S : (s, s) array, optional
        Leader matrix (default ``design.S``).
    """

    def __init__(self, design, S=None):
        if S is not None and design.S is None:
            from dataclasses import replace
            design = replace(design, S=np.asarray(S, float))
        self.design = design
        self.Kx, self.Keta, self.ks = law_gains(design)

    def command(self, x_i, s_i, eta_i):
        """u_i of (6), (q,), before the rate saturation sigma_r of (2)."""
        return self.Keta @ eta_i.ravel() - self.Kx @ x_i - self.ks * s_i


def hold_command(design, x, s, target=None):
    """Hold mode: keep the follower's output where it is, within its actuator limits.

    Law (6) for a constant leader at the hold target: ``u = sigma_r(-(B^T P (x - x*) +
    (s - s*)) / eps^2)`` with ``(x*, s*)`` the equilibrium of
    :func:`~zeppelin_swarm.core.lowgain.hold_target` (``A x* + B s* = 0``, ``C x* = y*``, the
    output where the hold began). The closed loop is that of Theorem 1 with a constant leader
    (``Gamma S w = 0``), so it brings ``x -> x*``, ``s -> s*`` while ``sigma_p`` and
    ``sigma_r`` keep the actuator inside ``p`` and ``r``.

    Parameters
    ----------
    design : FollowerDesign
    x, s : (n,), (q,) arrays
        Current plant and actuator state.
    target : HoldTarget, optional
        Default: the hold target at ``x``. A node computes it once when the hold begins and
        passes it on every tick, so that the vehicle settles where the hold began instead of
        drifting with it.

    Returns
    -------
    u : (q,) array
        The command, already inside ``[-r, r]``.
    """
    if target is None:
        target = hold_target(design, x)
    d = design
    u = -(d.B.T @ d.P @ (np.asarray(x, float) - target.x) + (np.asarray(s, float) - target.s))
    return sigma_r(u / d.eps ** 2, d.r)


def _block_diag(blocks, sparse):
    return sp.block_diag(blocks, format='csr') if sparse else sla.block_diag(*blocks)


class StackedLaw(ConsensusLaw):
    """Law (6) for all followers: the block-diagonal of the per-follower :func:`law_gains`.

    ``command(x, s, eta)`` takes the stacked plant and actuator states (n total, q total) and
    ``eta`` (N, s). Dense below ``sparse_above`` total states, sparse above.
    """

    def __init__(self, designs, sparse_above=400):
        gains = [law_gains(d) for d in designs]
        sparse = sum(d.n for d in designs) > sparse_above
        self.designs = list(designs)
        self.Kx = _block_diag([g[0] for g in gains], sparse)
        self.Keta = _block_diag([g[1] for g in gains], sparse)
        self.ks = np.concatenate([np.full(d.q, g[2]) for d, g in zip(designs, gains)])


# -- follower (2) ------------------------------------------------------------------------------
class Actuator:
    """Actuator of (2): ``ds/dt = sigma_r(u)`` with ``u`` held over ``dt``; output sigma_p(s)."""

    def __init__(self, p, r, dt):
        self.p, self.r, self.dt = p, r, float(dt)

    def step(self, s, u):
        """Actuator state one step later."""
        return s + self.dt * sigma_r(u, self.r)

    def output(self, s):
        """The applied actuator ``sigma_p(s)``."""
        return sigma_p(s, self.p)


class Plant:
    """Follower (2) at a fixed ``dt``: both saturations, exact linear part
    (:func:`plant_transition`).

    Parameters
    ----------
    A, B, W : arrays (n, n), (n, q), (n, s)
    S : (s, s) array
        Leader matrix (for the disturbance ``W w``).
    dt : float
        Step, s.
    p, r : float or (q,) arrays
        Position and rate limits.
    """

    def __init__(self, A, B, W, S, dt, p, r):
        self._build([plant_transition(A, B, W, S, dt)], dt, p, r, sparse=False)

    def _build(self, mats, dt, p, r, sparse):
        self.Ad = _block_diag([m[0] for m in mats], sparse)
        self.G0 = _block_diag([m[1] for m in mats], sparse)
        self.G1 = _block_diag([m[2] / dt for m in mats], sparse)
        self.Gw = np.vstack([m[3] for m in mats])
        self.has_w = bool(np.any(self.Gw))
        self.actuator = Actuator(p, r, dt)

    @classmethod
    def from_design(cls, design, dt):
        return cls(design.A, design.B, design.W, design.S, dt, design.p, design.r)

    def step(self, x, s, u, w=None):
        """``(x, s)`` one step later under command ``u`` (and leader state ``w`` for ``W w``)."""
        act = self.actuator
        s_new = act.step(s, u)
        v0, v1 = act.output(s), act.output(s_new)
        x_new = self.Ad @ x + self.G0 @ v0 + self.G1 @ (v1 - v0)
        if self.has_w and w is not None:
            x_new += self.Gw @ w
        return x_new, s_new


class StackedPlant(Plant):
    """All followers (2): the block-diagonal of the per-follower :class:`Plant` matrices.

    ``step(x, s, u, w)`` on the stacked states; ``p`` and ``r`` are per channel (q total).
    """

    def __init__(self, designs, dt, sparse_above=400):
        self.p = np.concatenate([np.full(d.q, d.p) for d in designs])
        self.r = np.concatenate([np.full(d.q, d.r) for d in designs])
        cache = {}                      # followers of one model share their matrices
        for d in designs:
            key = (d.A.tobytes(), d.B.tobytes(), d.W.tobytes(), d.A.shape, d.B.shape)
            if key not in cache:
                cache[key] = plant_transition(d.A, d.B, d.W, d.S, dt)
        self._build([cache[(d.A.tobytes(), d.B.tobytes(), d.W.tobytes(), d.A.shape, d.B.shape)]
                     for d in designs], dt, self.p, self.r,
                    sparse=sum(d.n for d in designs) > sparse_above)


# -- fused steppers of the simulator -----------------------------------------------------------
class NetworkObserver:
    """Observer (5) of all N followers and the leader (1) as one linear map per step.

    The transition of :func:`observer_transition` is ``Phi_i = a_i e^{S dt}``,
    ``Psi_i = b_i e^{S dt}`` with scalars ``a_i = e^{-mu d_i dt}``, ``b_i = (1 - a_i) / d_i``,
    so with ``H = [eta_1; ...; eta_N; w]`` ((N+1, s)) a step is ``H+ = M H e^{S^T dt}``,
    ``M = [[diag(a) + diag(b) A_ff, b * a_l0], [0, 1]]`` (the last row carries the leader).

    Parameters
    ----------
    S, mu, dt, graph
        As for :class:`StackedObserver`.
    order : (N,) int array, optional
        Follower index (0-based) held by each of the first N rows of ``H`` (default id order).
    kron_below : int
        ``(N+1) s`` up to which a step is one product with ``M (x) e^{S dt}`` (small networks);
        above, ``M`` is sparse and a step is two products.
    """

    def __init__(self, S, mu, dt, graph, order=None, kron_below=256):
        N = graph.n_followers
        self.E = sla.expm(np.asarray(S, float) * dt)
        adj = graph.adjacency
        deg = adj[1:].sum(axis=1)
        a = np.exp(-mu * deg * dt)
        b = np.where(deg > 0, (1.0 - a) / np.maximum(deg, 1), 0.0)
        M = sp.bmat([[sp.diags(a) + sp.diags(b) @ sp.csr_matrix(adj[1:, 1:]),
                      sp.csr_matrix((b * adj[1:, 0])[:, None])],
                     [None, sp.csr_matrix(np.ones((1, 1)))]], format='csr')
        perm = np.r_[np.arange(N) if order is None else np.asarray(order, int), N]
        self.M = M[perm][:, perm].tocsr()
        self.ET = self.E.T.copy()
        self.N = N
        size = (N + 1) * self.E.shape[0]
        self.K = np.kron(self.M.toarray(), self.E) if size <= kron_below else None

    def step(self, H, out):
        """``out = M H e^{S^T dt}``: every estimate and the leader one step later.

        ``H``, ``out``: (N+1, s) C-contiguous arrays.
        """
        if self.K is not None:
            np.matmul(self.K, H.reshape(-1), out=out.reshape(-1))
        else:
            np.matmul(self.M @ H, self.ET, out=out)


class FollowerBlock:
    """Law (6) and follower (2) for a block of followers, stepped with preallocated buffers.

    The followers are the columns of a block: either ``cols`` followers of one design (a
    dense ``(n, n) @ (n, cols)`` product per map instead of a block-diagonal matrix) or one
    column holding several different followers stacked (their matrices block-diagonal, their
    channels concatenated). The formulas are those of :func:`law_gains`, :class:`Plant` and
    :class:`Actuator`, rearranged:

    ``u = -Kx x - s / eps^2 + Keta eta``, ``s+ = s + dt sigma_r(u)``, ``v = sigma_p(s)``,
    ``x+ = Ad x + (G0 - G1 / dt) v + (G1 / dt) v+ + Gw w``.

    The state of a column is ``[x; v; s]`` (heights n, q, q; slices :attr:`x`, :attr:`v`,
    :attr:`s`), with ``v = sigma_p(s)`` kept alongside ``s`` so that it is clipped once per step.

    Parameters
    ----------
    designs : sequence of FollowerDesign
        The followers stacked in one column (one design for a block of identical followers).
    dt : float
        Step, s.
    cols : int
        Number of columns (followers of ``designs[0]`` when there is one design).
    """

    def __init__(self, designs, dt, cols=1):
        self.designs, self.cols, self.dt = list(designs), int(cols), float(dt)
        gains = [law_gains(d) for d in designs]
        mats = [plant_transition(d.A, d.B, d.W, d.S, dt) for d in designs]
        Kx, Keta = sla.block_diag(*[g[0] for g in gains]), sla.block_diag(*[g[1] for g in gains])
        ks = np.concatenate([np.full(d.q, g[2]) for d, g in zip(designs, gains)])
        Ad, G0 = sla.block_diag(*[m[0] for m in mats]), sla.block_diag(*[m[1] for m in mats])
        G1 = sla.block_diag(*[m[2] / dt for m in mats])
        Gw = np.vstack([m[3] for m in mats])
        n, q = Ad.shape[0], G0.shape[1]
        self.n, self.q = n, q
        self.x, self.v, self.s = slice(0, n), slice(n, n + q), slice(n + q, n + 2 * q)
        self.height = n + 2 * q
        self.L = np.hstack([-Kx, np.zeros((q, q)), -np.diag(ks)])        # [x; v; s] -> u part
        self.Keta = Keta
        self.Xv = np.hstack([Ad, G0 - G1])                                 # [x; v] -> x+ part
        self.G1 = G1
        self.Gw = Gw if np.any(Gw) else None
        self.p = np.concatenate([np.full(d.q, d.p) for d in designs])
        self.r = np.concatenate([np.full(d.q, d.r) for d in designs])
        full = np.ones((1, self.cols))                 # limits at the full shape: fast ufuncs
        self._p_hi, self._r_hi = self.p[:, None] * full, self.r[:, None] * full
        self._p_lo, self._r_lo = -self._p_hi, -self._r_hi
        self._uq = np.empty((q, self.cols))
        self._rq = np.empty((q, self.cols))
        self._xn = np.empty((n, self.cols))
        self._w = np.empty((n, 1))

    def initial(self, x, s):
        """Column states ``[x; sigma_p(s); s]`` from (n, cols) and (q, cols) arrays."""
        return np.vstack([x, sigma_p(s, self.p[:, None]), s])

    def bind(self, Z, eta, out, u, w=None):
        """The arguments of :meth:`advance` for these buffers (views made once)."""
        return (Z, Z[:self.n + self.q], Z[self.s], eta, out[self.x], out[self.v], out[self.s],
                u, w)

    def step(self, Z, eta, out, u, w=None):
        """One step of every column.

        Parameters
        ----------
        Z : (n + 2q, cols) array
            Column states ``[x; v; s]`` now.
        eta : (k s, cols) array
            The estimates of each column's followers, stacked.
        out : (n + 2q, cols) array
            Written with the column states one step later.
        u : (q, cols) array
            Written with the command of (6) before sigma_r.
        w : (s,) array
            Leader state (needed only when a follower has a disturbance ``W w``).
        """
        self.advance(*self.bind(Z, eta, out, u, w))

    def advance(self, Z, Zxv, Zs, eta, x_new, v_new, s_new, u, w):
        """:meth:`step` on the views of :meth:`bind` (what the simulator calls every step)."""
        np.matmul(self.L, Z, out=u)
        np.matmul(self.Keta, eta, out=self._uq)
        u += self._uq
        rate = self._rq
        np.minimum(u, self._r_hi, out=rate)
        np.maximum(rate, self._r_lo, out=rate)             # sigma_r(u)
        np.multiply(rate, self.dt, out=s_new)
        s_new += Zs
        np.minimum(s_new, self._p_hi, out=v_new)
        np.maximum(v_new, self._p_lo, out=v_new)           # sigma_p(s+)
        np.matmul(self.Xv, Zxv, out=x_new)
        np.matmul(self.G1, v_new, out=self._xn)
        x_new += self._xn
        if self.Gw is not None:
            np.matmul(self.Gw, w.reshape(-1, 1), out=self._w)
            x_new += self._w
