"""How far a follower can be from its slot while its reference moves within given limits.

The follower of a mission agent runs observer (5) fed the reference w(t) directly (a_i0 = 1,
gain mu) and law (6) on the shifted output (20), on plant (19) with both saturations (p = a_max,
r = j_max). Its tracking error ``e(t) = p_i(t) - (p_0(t) + Δp_i)`` is what the planner must keep
room for between a slot and an obstacle, and between two slots. :func:`tracking_bound` computes
it by a worst-case simulation: the loop is started at rest on its slot (its steady state) and
driven, per axis, by a family of reference motions that use the limits as hard as they allow —
time-optimal jerk-limited velocity changes (ruckig's velocity interface) between ``+v``, ``0``
and ``-v`` (full reversals and stop-and-go) held for every dwell time of a geometric series
from one control step to beyond the loop's settling time, and seeded random sequences of
velocity targets in ``[-v, v]`` at random dwell times. The bound is the largest error seen, per
axis, times :data:`SAFETY_FACTOR`; in D axes the error is at most ``sqrt(D)`` times it (each axis moves within its own
limits, as the planners' per-axis primitives do).

This is a simulation over a finite family, not a proof: the tests check it against reference
motions the family does not contain. Pure numpy/scipy/ruckig.
"""
from functools import lru_cache

import numpy as np
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig

from .lowgain import design_follower
from .models import uav_follower, uav_leader
from .steppers import law_gains, observer_transition, plant_transition

__all__ = ['reference_motions', 'tracking_errors', 'tracking_bound', 'SAFETY_FACTOR']

#: The bound is the worst error seen over the family times this (the family is finite: seeded
#: random rest-to-rest moves outside it came within 0.1 % above its worst).
SAFETY_FACTOR = 1.1


def reference_motions(limits, dt, duration=12.0, dwells=None, random_sequences=6, seed=0):
    """Reference states ``w = (p, v, a, j)`` of 1-D motions within ``limits``.

    The family is homogeneous in the limits: with ``(v, a, j)`` all scaled by c, every
    time-optimal velocity change keeps its switching times and its states scale by c (the
    random targets are ``v`` times seeded draws in [-1, 1]). So the motions are computed once
    per ratio ``(a / v, j / v)`` at ``v = 1`` and scaled: the bisection of the derated limits
    (:func:`zeppelin_swarm.agent.tracking.planner_bounds`) asks for one ratio nine times.

    Parameters
    ----------
    limits : (float, float, float)
        ``(v, a, j)`` the reference keeps [m/s, m/s^2, m/s^3].
    dt : float
        Sample step [s].
    duration : float
        Length of every motion [s].
    dwells : sequence of float, optional
        Times [s] a velocity target is held before the next (default: 0.25 s to 4 s, doubling).
    random_sequences : int
        Motions with random targets and dwells (seeded by ``seed``).
    seed : int

    Returns
    -------
    ndarray, (T, M, 4)
        T samples of M motions; every motion starts at rest at 0.
    """
    v, a, j = (float(x) for x in limits)
    if not v > 0:
        raise ValueError(f'reference limits: v must be > 0, got {v}')
    dwells = None if dwells is None else tuple(float(d) for d in dwells)
    return v * _unit_motions(a / v, j / v, float(dt), float(duration), dwells,
                             int(random_sequences), int(seed))


@lru_cache(maxsize=16)
def _unit_motions(a, j, dt, duration, dwells, random_sequences, seed):
    out = _motions((1.0, a, j), dt, duration, dwells, random_sequences, seed)
    out.flags.writeable = False
    return out


def _motions(limits, dt, duration, dwells, random_sequences, seed):
    """The family of :func:`reference_motions` at ``limits``, computed by ruckig."""
    v, a, j = (float(x) for x in limits)
    if dwells is None:
        dwells = 0.25 * 2.0 ** np.arange(5)
    rng = np.random.default_rng(seed)
    T = int(round(duration / dt))
    plans = []
    for dwell in dwells:
        for pattern in ((v, -v), (v, 0.0), (v, 0.0, -v, 0.0)):
            plans.append([(pattern[k % len(pattern)], float(dwell)) for k in range(
                int(np.ceil(duration / dwell)) + 1)])
    for _ in range(random_sequences):
        seq, t = [], 0.0
        while t < duration:
            d = float(rng.uniform(0.2, 4.0))
            seq.append((float(rng.uniform(-v, v)), d))
            t += d
        plans.append(seq)
    out = np.zeros((T, len(plans), 4))
    otg = Ruckig(1, dt)
    for m, seq in enumerate(plans):
        inp, res = InputParameter(1), OutputParameter(1)
        inp.control_interface = ControlInterface.Velocity
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
        inp.current_position, inp.current_velocity, inp.current_acceleration = [0.0], [0.0], [0.0]
        k, switch = 0, 0.0
        for n in range(T):
            if n * dt >= switch and k < len(seq):
                inp.target_velocity = [seq[k][0]]
                switch += seq[k][1]
                k += 1
            a_prev = inp.current_acceleration[0]
            status = otg.update(inp, res)
            if status not in (Result.Working, Result.Finished):
                raise RuntimeError(f'ruckig failed on a reference motion ({status})')
            res.pass_to_input(inp)
            out[n, m] = (inp.current_position[0], inp.current_velocity[0],
                         inp.current_acceleration[0], (inp.current_acceleration[0] - a_prev) / dt)
    return out


def tracking_errors(design, mu, dt, w):
    """Per motion the largest |p_i - p_0| of one follower axis fed the references ``w``.

    Parameters
    ----------
    design : FollowerDesign
        1-D design of model (19) against leader (18) (:func:`tracking_bound` builds it).
    mu : float
        Gain of observer (5).
    dt : float
        Control step [s] of the follower and the plant.
    w : ndarray, (T, M, 4)
        Reference states (p, v, a, j) per sample and motion (:func:`reference_motions`).

    Returns
    -------
    ndarray, (M,)
        Largest tracking error [m] of each motion, the loop started on the reference (estimate
        eta = w(0), vehicle p, v, a those of w(0)).
    """
    Phi, Psi = observer_transition(design.S, mu, 1, dt)
    Kx, Keta, ks = law_gains(design)
    Ad, G0, G1, _ = plant_transition(design.A, design.B, design.W, design.S, dt)
    G1 = G1 / dt
    M = w.shape[1]
    # the loop starts on its reference: the estimate and the vehicle's p, v, a equal to it
    eta = w[0].T.copy()                       # (4, M)
    x = w[0, :, :2].T.copy()
    s = w[0, :, 2][None].copy()
    worst = np.zeros(M)
    for n in range(w.shape[0]):
        np.maximum(worst, np.abs(x[0] - w[n, :, 0]), out=worst)
        # the follower steps observer (5) on w(t) first, then law (6) takes eta(t + dt)
        eta = Phi @ eta + Psi @ w[n].T
        u = Keta @ eta - Kx @ x - ks * s
        s_new = s + dt * np.clip(u, -design.r, design.r)
        v0, v1 = np.clip(s, -design.p, design.p), np.clip(s_new, -design.p, design.p)
        x = Ad @ x + G0 @ v0 + G1 @ (v1 - v0)
        s = s_new
    return worst


@lru_cache(maxsize=64)
def _bound(eps, mu, dt, a_max, j_max, limits, duration):
    S, Q = uav_leader(1)
    A, B, C, W = uav_follower(1)
    design = design_follower(A, B, C, W, S, Q, eps, a_max, j_max)
    w = reference_motions(limits, dt, duration)
    return SAFETY_FACTOR * float(tracking_errors(design, mu, dt, w).max())


def tracking_bound(eps, mu, dt, a_max, j_max, limits, dimension=2, duration=12.0):
    """The tracking bound [m] of a mission follower whose reference moves within ``limits``.

    Parameters
    ----------
    eps : float
        Low-gain parameter of the ARE (4).
    mu : float
        Gain of observer (5).
    dt : float
        Control step [s].
    a_max, j_max : float
        The vehicle's limits p and r of (2) [m/s^2, m/s^3].
    limits : (float, float, float)
        ``(v, a, j)`` the reference keeps, per axis.
    dimension : int
        D; the bound is ``sqrt(D)`` times the per-axis worst case.
    duration : float
        Length of each simulated motion [s].

    Returns
    -------
    float
        The largest distance [m] between the agent and its slot seen over the motions, times
        :data:`SAFETY_FACTOR`.
    """
    per_axis = _bound(float(eps), float(mu), float(dt), float(a_max), float(j_max),
                      tuple(float(x) for x in limits), float(duration))
    return float(np.sqrt(dimension) * per_axis)
