"""The honest outcome of a mission flight, computed from the agents' own trajectories.

One function, :func:`flight_outcome`, used alike by ``zeppelin-swarm mission`` (the in-process
flight), ``zeppelin-swarm plot`` (a recording) and ``zeppelin-swarm swarm`` (the processes):

- **targets** — target k counts as reached by the *swarm* at the first sample time, not earlier
  than the swarm reached target k - 1, at which the agents' centroid is within
  ``target_radius + tolerance`` of it (``tolerance``: the tracking bound the planner keeps
  between a slot and its agent). The virtual leader entering ``target_radius`` (the paper's rule
  for handing out the next target) is reported beside it, as ``leader_at_s``, but is not
  success;
- **safety** — from the agents' sampled positions, velocities, accelerations and jerks:
  least pairwise centre distance against ``2 r``, least obstacle clearance of the agent discs
  (centre distance to the nearest obstacle minus ``r``; negative: overlap) against 0, least
  distance of the discs to the area's walls against 0, and the largest per-axis |v|, |a|, |j|
  against the vehicle limits of the file.

:func:`failures` turns an outcome into the list of what failed; :func:`failure_line` into the one
line the commands print before they exit 1. Pure numpy; positions are metres in the world frame.
"""
import numpy as np

__all__ = ['SwarmProgress', 'flight_outcome', 'failures', 'failure_line', 'swarm_reached']

#: Slack on the limit checks (floating-point sums of saturated values).
_LIMIT_TOL = 1e-6


class SwarmProgress:
    """Which targets the swarm has reached so far, fed one sample at a time (the rule of
    :func:`swarm_reached`, for a flight in progress: the simulator and the process watcher
    end a flight ``settle_s`` after the swarm, not its virtual leader, reached the last one).

    Parameters
    ----------
    targets : array_like, (K, D)
        Targets in the order they must be reached [m].
    radius : float
        Distance of the agents' centroid at which a target counts as reached [m].

    Attributes
    ----------
    reached : list of float
        Sample time [s] at which each target reached so far was reached.
    """

    def __init__(self, targets, radius):
        self.targets = np.asarray(targets, float).reshape(len(targets), -1)
        self.radius = float(radius)
        self.reached = []

    @property
    def done(self):
        return len(self.reached) == len(self.targets)

    def update(self, t, centroid):
        """Take the centroid [m] at time ``t`` [s]; one sample may reach several targets in
        turn. Returns :attr:`done`."""
        c = np.asarray(centroid, float)
        while not self.done:
            target = self.targets[len(self.reached)]
            if np.linalg.norm(c[:target.size] - target) > self.radius:
                break
            self.reached.append(float(t))
        return self.done


def swarm_reached(times, centroids, targets, radius):
    """When the swarm reached each target, in order (:class:`SwarmProgress` over a flight).

    Parameters
    ----------
    times : array_like, (T,)
        Sample times [s].
    centroids : array_like, (T, D)
        The agents' centroid at each sample [m].
    targets : array_like, (K, D)
        Targets in the order they must be reached [m].
    radius : float
        Distance at which a target counts as reached [m].

    Returns
    -------
    list of float or None, (K,)
        Per target the first sample time at which the centroid is within ``radius`` of it, not
        earlier than the time of the target before; ``None`` from the first target missed on.
    """
    progress = SwarmProgress(targets, radius)
    for t, c in zip(np.asarray(times, float), np.asarray(centroids, float)):
        if progress.update(t, c):
            break
    return progress.reached + [None] * (len(progress.targets) - len(progress.reached))


def flight_outcome(times, P, V, A, J, *, targets, target_radius, tolerance, agent_radius,
                   world, limits, leader_reached=()):
    """The outcome of a flight: per target who reached it and when, and every safety figure.

    Parameters
    ----------
    times : array_like, (T,)
        Sample times [s] (mission time).
    P, V, A, J : array_like, (T, N, D)
        Each agent's position [m], velocity [m/s], acceleration [m/s^2] and jerk [m/s^3] per
        sample (ENU world) — the agents' own, not their slots' or the leader's.
    targets : array_like, (K, D)
        The mission's targets, in order [m].
    target_radius : float
        The file's ``target_radius`` [m].
    tolerance : float
        How far an agent may be from its slot (the tracking bound the planner keeps) [m]; the
        centroid counts as at a target within ``target_radius + tolerance``.
    agent_radius : float
        r [m]: separation needs ``2 r``, clearance is measured from the disc of radius r.
    world : World
        The map (obstacles and area).
    limits : (float, float, float)
        The vehicle limits ``(v_max, a_max, j_max)`` of the file, per axis.
    leader_reached : sequence of float
        Times [s] at which the virtual leader entered ``target_radius`` of each target in turn
        (the paper's rule); reported only.

    Returns
    -------
    dict
        ``targets``: per target ``{target, swarm_at_s, leader_at_s, reached}``;
        ``reached_all_targets`` (every target reached by the swarm, in order);
        ``mission_time_s`` (when the swarm reached the last one, else None);
        ``separation``, ``clearance``, ``area``, ``speed``, ``accel``, ``jerk``: each
        ``{value, limit, ok}`` (``value`` the least distance or the largest magnitude);
        ``safe`` (every figure ok) and ``complete`` (safe and every target reached).
    """
    t = np.asarray(times, float)
    P, V, A, J = (np.asarray(x, float) for x in (P, V, A, J))
    T, N, D = P.shape
    r = float(agent_radius)
    targets = np.asarray(targets, float)
    radius = float(target_radius) + float(tolerance)
    swarm = swarm_reached(t, P.mean(axis=1), targets, radius)
    leader = [float(x) for x in leader_reached] + [None] * (len(targets) - len(leader_reached))
    per_target = [dict(target=[float(v) for v in targets[k]], swarm_at_s=swarm[k],
                       leader_at_s=leader[k], reached=swarm[k] is not None)
                  for k in range(len(targets))]
    done = all(s is not None for s in swarm)

    if N > 1:
        iu = np.triu_indices(N, 1)
        gaps = np.linalg.norm(P[:, iu[0]] - P[:, iu[1]], axis=2)
        sep = float(gaps.min())
    else:
        sep = float('inf')
    flat = P.reshape(-1, D)
    clear = float(world.clearance(flat).min()) - r
    wall = float(np.minimum(flat - world.lo, world.hi - flat).min()) - r

    def least(value, limit):
        return dict(value=value, limit=limit, ok=bool(value >= limit))

    def most(x, limit):
        value = float(np.abs(x).max()) if x.size else 0.0
        return dict(value=value, limit=float(limit), ok=bool(value <= limit + _LIMIT_TOL))
    v_max, a_max, j_max = limits
    out = dict(
        targets=per_target, reached_all_targets=bool(done),
        mission_time_s=swarm[-1] if done and len(swarm) else None,
        tolerance=float(tolerance),
        separation=least(sep, 2 * r), clearance=least(clear, 0.0), area=least(wall, 0.0),
        speed=most(V, v_max), accel=most(A, a_max), jerk=most(J, j_max))
    out['safe'] = all(out[k]['ok'] for k in _SAFETY)
    out['complete'] = bool(out['safe'] and done)
    return out


_SAFETY = ('separation', 'clearance', 'area', 'speed', 'accel', 'jerk')
_WHAT = dict(separation='min separation {value:.3f} m < 2r = {limit:.3f} m',
             clearance='min obstacle clearance {value:.3f} m < 0 (an agent disc overlapped an '
                       'obstacle)',
             area='min clearance to the area walls {value:.3f} m < 0',
             speed='max speed {value:.3f} m/s > v_max {limit:g}',
             accel='max acceleration {value:.3f} m/s^2 > a_max {limit:g}',
             jerk='max jerk {value:.3f} m/s^3 > j_max {limit:g}')


def failures(outcome):
    """What failed in an outcome of :func:`flight_outcome`, one phrase each (empty: flown)."""
    out = [_WHAT[k].format(**outcome[k]) for k in _SAFETY if not outcome[k]['ok']]
    missed = [k for k, tg in enumerate(outcome['targets']) if not tg['reached']]
    if missed:
        k = missed[0]
        tg = outcome['targets'][k]
        who = ('the virtual leader reached it at t = {:.2f} s, the agents did not'
               .format(tg['leader_at_s']) if tg['leader_at_s'] is not None
               else 'neither the leader nor the agents reached it')
        out.append(f'target {k} {tg["target"]} missed by the swarm ({who}; '
                   f'{len(missed)} of {len(outcome["targets"])} missed)')
    return out


def failure_line(outcome, prog='zeppelin-swarm'):
    """The one line to print when a flight failed (None when it did not)."""
    what = failures(outcome)
    return f'{prog}: mission failed: ' + '; '.join(what) if what else None
