"""Communication digraph of Section 2: adjacency, Laplacian, L_fl / L_ff, Assumption 1, mu.

Node 0 is the leader, nodes 1..N the followers. An edge ``[j, i]`` means follower ``i`` hears
``j`` (``(j, i) in E``, so ``a_ij = 1``).
"""
from collections import deque
from functools import cached_property

import numpy as np

from ..errors import AssumptionError

__all__ = ['Graph', 'observer_matrix', 'observer_abscissa', 'check_mu', 'choose_mu']


class Graph:
    """The digraph G of Section 2 over the leader 0 and followers 1..N.

    Parameters
    ----------
    edges : iterable of (int, int)
        Pairs ``(j, i)``: follower ``i`` (1..N) hears node ``j`` (0..N, ``j != i``).
    n_followers : int
        N.

    Raises
    ------
    ValueError
        An edge is malformed, names an unknown node, is a self-loop, points into the leader or
        is repeated. (Scenario parsers check these first and name the key.)
    """

    def __init__(self, edges, n_followers):
        n = int(n_followers)
        if n < 1:
            raise ValueError(f'n_followers: expected at least 1, got {n_followers!r}')
        self.n_followers = n
        self.edges = []
        adj = np.zeros((n + 1, n + 1))
        for k, edge in enumerate(edges):
            j, i = (int(v) for v in edge)
            if not (0 <= j <= n and 1 <= i <= n):
                raise ValueError(f'edge {k} [{j}, {i}]: expected [j, i] with j in 0..{n}, '
                                 f'i in 1..{n} (0 is the leader and has no in-neighbours)')
            if j == i:
                raise ValueError(f'edge {k} [{j}, {i}]: a self-loop')
            if adj[i, j]:
                raise ValueError(f'edge {k} [{j}, {i}]: repeated')
            adj[i, j] = 1.0
            self.edges.append((j, i))
        adj.setflags(write=False)
        self.adjacency = adj
        """(N+1, N+1) adjacency matrix, ``a_ij = 1`` when i hears j."""
        lap = np.diag(adj.sum(axis=1)) - adj
        lap.setflags(write=False)
        self.laplacian = lap
        """(N+1, N+1) Laplacian, ``l_ii = sum_j a_ij``, ``l_ij = -a_ij``."""
        self.L_fl = lap[1:, 0]
        """(N,) column of the partition ``[[0, 0], [L_fl, L_ff]]`` (``-a_i0``)."""
        self.L_ff = lap[1:, 1:]
        """(N, N) follower block of the Laplacian."""
        self._dist = self._hop_distances()

    # -- neighbourhoods ------------------------------------------------------------------------
    def in_neighbors(self, i):
        """Followers (ids 1..N) that follower ``i`` hears (the leader is not included)."""
        return [int(j) for j in np.flatnonzero(self.adjacency[i, 1:]) + 1]

    def hears_leader(self, i):
        """True when ``a_i0 = 1``."""
        return bool(self.adjacency[i, 0])

    def in_degree(self, i):
        """``sum_{j=0..N} a_ij``, the number of nodes follower ``i`` hears (leader included)."""
        return int(self.adjacency[i].sum())

    def out_neighbors(self, j):
        """Followers that hear node ``j``."""
        return [int(i) for i in np.flatnonzero(self.adjacency[1:, j]) + 1]

    # -- paths ---------------------------------------------------------------------------------
    def _hop_distances(self):
        n = self.n_followers + 1
        dist = np.full((n, n), np.inf)
        for src in range(n):
            dist[src, src] = 0
            queue = deque([src])
            while queue:
                u = queue.popleft()
                for v in np.flatnonzero(self.adjacency[:, u]):
                    if dist[src, v] == np.inf:
                        dist[src, v] = dist[src, u] + 1
                        queue.append(v)
        dist.setflags(write=False)
        return dist

    @property
    def distances(self):
        """(N+1, N+1) hop counts of the shortest directed path from row to column (inf if none)."""
        return self._dist

    @cached_property
    def laplacian_abscissa(self):
        """``min Re lambda(L_ff)``, > 0 under Assumption 1 (computed once: a dense eigenvalue
        problem of size N, seconds for 1,000 followers)."""
        return float(np.min(np.linalg.eigvals(self.L_ff).real))

    @property
    def diameter(self):
        """d: the longest of the shortest directed paths between ordered pairs that are joined.

        Over all N+1 nodes; unreachable pairs are left out (Assumption 1 makes every follower
        reachable from the leader, so d is finite and at least 1).
        """
        finite = self._dist[np.isfinite(self._dist)]
        return int(finite.max())

    @property
    def follower_diameter(self):
        """Diameter among followers only (inf when some follower cannot reach another)."""
        sub = self._dist[1:, 1:]
        return float(sub.max()) if not np.all(np.isfinite(sub)) else int(sub.max())

    def unreachable(self):
        """Followers with no directed path from the leader."""
        return [int(i) for i in np.flatnonzero(~np.isfinite(self._dist[0, 1:])) + 1]

    def spanning_tree(self):
        """Parent of every follower on a shortest-path tree rooted at the leader ({i: j})."""
        self.check_leader_reachable()
        parent = {}
        for i in range(1, self.n_followers + 1):
            parent[i] = next(j for j in np.flatnonzero(self.adjacency[i])
                             if self._dist[0, j] == self._dist[0, i] - 1)
            parent[i] = int(parent[i])
        return parent

    def check_leader_reachable(self):
        """Assumption 1: a directed path from the leader to every follower.

        Raises
        ------
        AssumptionError
            Naming the followers that cannot be reached.
        """
        missing = self.unreachable()
        if missing:
            raise AssumptionError(
                'Assumption 1 violated: no directed path from the leader 0 to follower'
                + ('s ' if len(missing) > 1 else ' ') + ', '.join(map(str, missing)))
        return self


def observer_matrix(S, graph, mu):
    """The error matrix of observer (5): ``I_N (x) S - mu L_ff (x) I_s``, shape (N s, N s)."""
    S = np.asarray(S, dtype=float)
    return np.kron(np.eye(graph.n_followers), S) - mu * np.kron(graph.L_ff, np.eye(S.shape[0]))


def observer_abscissa(S, graph, mu):
    """Largest real part of the spectrum of :func:`observer_matrix` (the predicted decay rate
    of the observer error is its negative), from the spectra of S and L_ff without forming the
    Kronecker product: eig = {lambda_S - mu lambda_L}."""
    lam_s = np.linalg.eigvals(np.asarray(S, dtype=float))
    return float(np.max(lam_s.real) - mu * graph.laplacian_abscissa)


def check_mu(S, graph, mu):
    """Check that ``I_N (x) S - mu L_ff (x) I_s`` is Hurwitz (observer (5)); return its abscissa.

    Raises
    ------
    AssumptionError
        When it is not, with the abscissa and the smallest mu that would do.
    """
    graph.check_leader_reachable()
    alpha = observer_abscissa(S, graph, mu)
    if not alpha < 0:
        need = max(0.0, np.max(np.linalg.eigvals(np.asarray(S, float)).real)) \
            / graph.laplacian_abscissa
        raise AssumptionError(
            f'observer (5): I_N (x) S - mu L_ff (x) I_s is not Hurwitz for mu = {mu:g} '
            f'(largest real part {alpha:.4g}); mu must exceed {need:.4g}')
    return alpha


def choose_mu(S, graph, rate=1.0):
    """``mu: auto``: the mu that makes the observer error decay at ``rate`` (1/s).

    The spectrum of ``I_N (x) S - mu L_ff (x) I_s`` is ``{lambda_S - mu lambda_L}``; with
    ``a = max Re lambda(S)`` and ``l = min Re lambda(L_ff) > 0`` (Assumption 1) its abscissa is
    ``a - mu l``, so ``mu = (max(a, 0) + rate) / l`` gives abscissa ``-rate`` (or better).
    """
    graph.check_leader_reachable()
    a = float(np.max(np.linalg.eigvals(np.asarray(S, dtype=float)).real))
    return (max(a, 0.0) + float(rate)) / graph.laplacian_abscissa
