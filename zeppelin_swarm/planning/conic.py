"""Small conic programs solved directly with Clarabel (no modelling layer per call).

Clarabel solves ``min q . x`` (here ``P = 0``) subject to ``G x + s = h``, ``s`` in a product of
cones. The callers in :mod:`.iris` and :mod:`.intersection` keep the sparsity pattern of ``G``
per problem size (:class:`Pattern`) and fill in the values in numpy, which costs microseconds
where a modelling layer's canonicalisation costs milliseconds.
"""
import clarabel
import numpy as np
from scipy import sparse

__all__ = ['Pattern', 'solve_conic', 'settings', 'SOLVED', 'PRIMAL_INFEASIBLE', 'DUAL_INFEASIBLE']

SOLVED = (clarabel.SolverStatus.Solved, clarabel.SolverStatus.AlmostSolved)
PRIMAL_INFEASIBLE = (clarabel.SolverStatus.PrimalInfeasible,
                     clarabel.SolverStatus.AlmostPrimalInfeasible)
DUAL_INFEASIBLE = (clarabel.SolverStatus.DualInfeasible,
                   clarabel.SolverStatus.AlmostDualInfeasible)



def settings(tolerance=None):
    """Clarabel settings, quiet; ``tolerance`` sets the gap and feasibility tolerances (default
    Clarabel's 1e-8)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    if tolerance is not None:
        s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = float(tolerance)
    return s


_DEFAULT = settings()


class Pattern:
    """The sparsity pattern of a constraint matrix ``G`` (m, n) given by COO positions, with its
    CSC ordering computed once; :meth:`matrix` fills in the values of one problem.

    Parameters
    ----------
    rows, cols : array_like of int (nnz,)
        Positions of the entries, each (row, col) at most once.
    shape : (m, n)
    """

    def __init__(self, rows, cols, shape):
        rows, cols = np.asarray(rows, np.int64), np.asarray(cols, np.int64)
        self.shape = tuple(shape)
        self._order = np.lexsort((rows, cols))            # CSC order: by column, then row
        self._indices = rows[self._order]
        self._indptr = np.zeros(self.shape[1] + 1, dtype=np.int64)
        np.cumsum(np.bincount(cols, minlength=self.shape[1]), out=self._indptr[1:])

    def matrix(self, vals):
        """``G`` as a CSC matrix from the values ``vals`` (nnz,) in the COO order given."""
        return sparse.csc_matrix((np.asarray(vals, float)[self._order], self._indices,
                                  self._indptr), shape=self.shape)


def solve_conic(q, G, h, cones, options=None):
    """Solve ``min q . x`` s.t. ``G x + s = h``, ``s`` in ``cones``, with a fresh Clarabel solver.

    No solver is kept between calls: a kept solver updated with new data (as cvxpy re-solves a
    problem) answers within the tolerance but not bit for bit the same as a fresh one, and
    which answer came depended on the problems solved before it in the process, so a mission's
    outcome depended on what had run before it. Building the solver costs a few microseconds
    for these sizes (the sparsity pattern is kept by the caller, :class:`Pattern`).

    Parameters
    ----------
    q : ndarray (n,)
    G : scipy.sparse.csc_matrix (m, n)
        E.g. from :meth:`Pattern.matrix`.
    h : ndarray (m,)
    cones : list of clarabel cones (``NonnegativeConeT``, ``SecondOrderConeT``, ...)
        In row order, their sizes summing to m.
    options : clarabel.DefaultSettings, optional
        From :func:`settings` (default: quiet, Clarabel's tolerances).

    Returns
    -------
    status : clarabel.SolverStatus
    x : ndarray (n,)
        A function of the arguments only.
    """
    solution = clarabel.DefaultSolver(_zero(len(q)), q, G, h, cones,
                                      options or _DEFAULT).solve()
    return solution.status, np.asarray(solution.x)


_ZEROS = {}


def _zero(n):
    """The (n, n) zero P, built once per size."""
    if n not in _ZEROS:
        _ZEROS[n] = sparse.csc_matrix((n, n))
    return _ZEROS[n]
