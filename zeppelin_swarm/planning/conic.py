"""Small conic programs solved directly with Clarabel (no modelling layer per call).

Clarabel solves ``min q . x`` (here ``P = 0``) subject to ``G x + s = h``, ``s`` in a product of
cones. The callers in :mod:`.iris` and :mod:`.intersection` assemble ``G`` from index triplets
in numpy, which costs tens of microseconds where a modelling layer's canonicalisation costs
milliseconds.
"""
import clarabel
import numpy as np
from scipy import sparse

__all__ = ['solve_conic', 'settings', 'SOLVED', 'PRIMAL_INFEASIBLE', 'DUAL_INFEASIBLE']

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


def solve_conic(q, rows, cols, vals, h, cones, options=None):
    """Solve ``min q . x`` s.t. ``G x + s = h``, ``s`` in ``cones``; ``G`` from COO triplets.

    Parameters
    ----------
    q : ndarray (n,)
    rows, cols, vals : ndarrays (nnz,)
        Entries of ``G`` (m, n), each (row, col) at most once.
    h : ndarray (m,)
    cones : list of clarabel cones (``NonnegativeConeT``, ``SecondOrderConeT``, ...)
        In row order, their sizes summing to m.
    options : clarabel.DefaultSettings, optional
        From :func:`settings` (default: quiet, Clarabel's tolerances).

    Returns
    -------
    status : clarabel.SolverStatus
    x : ndarray (n,)
    """
    n, m = len(q), len(h)
    order = np.lexsort((rows, cols))                   # CSC order: by column, then row
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(cols, minlength=n), out=indptr[1:])
    G = sparse.csc_matrix((np.asarray(vals, float)[order], np.asarray(rows)[order], indptr),
                          shape=(m, n))
    solution = clarabel.DefaultSolver(_zero(n), q, G, h, cones, options or _DEFAULT).solve()
    return solution.status, np.asarray(solution.x)


_ZEROS = {}


def _zero(n):
    """The (n, n) zero P, built once per size."""
    if n not in _ZEROS:
        _ZEROS[n] = sparse.csc_matrix((n, n))
    return _ZEROS[n]
