"""Latency compensation: the leader's flow ``e^{S tau}`` of (1), cheap enough to apply per tick.

A follower hears stamped estimates ``eta_j(t_j)`` and leader states ``w(t_0)`` and brings each to
its own time ``t`` before observer (5) uses it: ``eta_j(t) ~ e^{S (t - t_j)} eta_j(t_j)`` (exact
for the leader, and for an estimate once the observers agree). A full matrix exponential per
message costs a few hundred microseconds for the 12-state UAV leader (18); :class:`Propagator`
splits ``tau = k h + r`` with ``0 <= r < h`` and uses a cached ``e^{S k h}`` times a short Taylor
series of ``e^{S r}`` applied to the vector (one stacked matrix-vector product).

Late ticks: a fixed-``dt`` loop that wakes late catches up the steps it owes, at most
``CATCH_UP_S`` of them (:func:`catch_up`), or ``MOTION_CATCH_UP_S`` in a loop that integrates a
vehicle's motion; the one policy of the follower, plant and bridge loops.
"""
import math

import numpy as np
import scipy.linalg as sla

__all__ = ['Propagator', 'CATCH_UP_S', 'MOTION_CATCH_UP_S', 'catch_up']

#: Longest stretch [s] a control loop catches up in one tick after a stall (the follower's 50
#: steps at its default 200 Hz); beyond it the lost time is skipped, not replayed. Loops that
#: integrate a vehicle's motion catch up :data:`MOTION_CATCH_UP_S`.
CATCH_UP_S = 0.25

#: Longest stretch [s] a loop that integrates a vehicle's motion (the plant's physics, the
#: bridge's references) catches up: twice ``CATCH_UP_S``, so a short stall does not lose motion.
MOTION_CATCH_UP_S = 2 * CATCH_UP_S


def catch_up(t, now, dt, limit=CATCH_UP_S):
    """Steps of ``dt`` [s] that take a loop from its time ``t`` to ``now`` [s], at most ``limit``
    [s] of them: ``(steps, skipped)``, ``skipped`` True when more were due (the loop then
    decides how to skip the rest)."""
    steps, most = int(round((now - t) / dt)), int(round(limit / dt))
    return (steps, False) if steps <= most else (most, True)


class Propagator:
    """``e^{S tau} eta`` for any ``tau`` (s), with a truncation error below ``tol`` (relative).

    Parameters
    ----------
    S : (s, s) array
        Leader matrix of (1).
    horizon : float
        Largest ``|tau|`` (s) whose ``e^{S k h}`` factors are cached; beyond it each call takes a
        full matrix exponential.
    tol : float
        Bound on the relative error of the Taylor factor: the step ``h`` is chosen so that
        ``(|S| h)^(terms+1) / (terms+1)! <= tol`` with ``terms = 4``.
    """

    TERMS = 4

    def __init__(self, S, horizon=1.0, tol=1e-12):
        self.S = np.asarray(S, dtype=float)
        norm = float(np.linalg.norm(self.S, 2))
        fact = math.factorial(self.TERMS + 1)
        h = (tol * fact) ** (1.0 / (self.TERMS + 1)) / norm if norm > 0 else horizon
        self.h = float(min(h, horizon, 1e-2))
        self.k_max = int(math.ceil(horizon / self.h))
        self._cache = {}
        # the Taylor terms S^j / j!, j = 1..TERMS, stacked: one product gives all of them
        powers, term = [], np.eye(self.S.shape[0])
        for j in range(1, self.TERMS + 1):
            term = term @ self.S / j
            powers.append(term)
        self._taylor = np.vstack(powers)                     # (TERMS s, s)
        self._exponents = np.arange(1, self.TERMS + 1)

    def _factor(self, k):
        mat = self._cache.get(k)
        if mat is None:
            mat = sla.expm(self.S * (k * self.h))
            if abs(k) <= self.k_max:
                self._cache[k] = mat
        return mat

    def __call__(self, eta, tau):
        """``e^{S tau} eta``; ``eta`` (s,), ``tau`` in seconds (negative allowed)."""
        k = math.floor(tau / self.h)
        r = tau - k * self.h
        eta = np.asarray(eta, dtype=float)
        out = eta + (r ** self._exponents) @ (self._taylor @ eta).reshape(self.TERMS, -1)
        return out if k == 0 else self._factor(k) @ out
