"""Rules of the framework cycle that keep every flown plan a checked one (issue 11, item 2).

Pure numpy. :class:`~zeppelin_swarm.planning.cycle.AgentPlanner` calls these; they hold no
state of their own.

- :func:`sensed_bounds` — the area cut to what an agent can see, so that an IRIS region (and a
  plan checked in it, its braking tail and its stop point) is free of *every* obstacle, not
  only the seen ones.
- :func:`sensing_shortfall` — whether a template can ever fit what all its agents sense while
  they fly it (the area of :func:`sensed_bounds` around each slot, intersected).
- :func:`decided_template` — which template a cycle flies, given the vote's choice, when the
  agreed leader is a fallback (recursive feasibility) or the cycle is a HOLD.
- :func:`least_switch_gap`, :func:`least_slot_gap` — the least distance between two slots
  while a switch moves them, and over every template and switch of a set: constraint (25) of
  a switch, and the room the tracking bound must fit.
- :func:`switch_check_times` — over which times a template switch's moving slots must stay in
  the common region before it starts: the horizon, and, along a fallback leader (which no later
  cycle re-plans), the whole rest of that plan and of the switch.
"""
import numpy as np

__all__ = ['sensed_bounds', 'sensing_shortfall', 'decided_template', 'switch_check_times', 'least_switch_gap',
           'least_slot_gap']


def sensed_bounds(bounds, centre, sensing_radius):
    """The area ``A x <= b`` cut to the polytope inscribed in the sensing ball.

    Parameters
    ----------
    bounds : (A (m, D), b (m,))
        The area as halfspaces (``World.bounds``), world frame [m].
    centre : array_like, (D,)
        The agent's position [m].
    sensing_radius : float
        R [m]; ``inf`` leaves the area as it is.

    Returns
    -------
    (A, b)
        With a finite R the area's rows plus, in 2-D, the 8 faces of the regular octagon with
        its vertices on the circle of radius R (inradius ``R cos(pi/8)``), in 3-D the 6 faces of
        the cube of half-width ``R / sqrt 3``. Every point of the result lies within R of the
        agent, so every obstacle that meets it is one the agent sees.
    """
    A, b = (np.asarray(x, float) for x in bounds)
    R = float(sensing_radius)
    if not np.isfinite(R):
        return A, b
    c = np.asarray(centre, float).reshape(-1)
    N, inradius = _sensing_faces(c.size)
    return np.vstack([A, N]), np.concatenate([b, N @ c + R * inradius])


def _sensing_faces(dimension):
    """Unit face normals of :func:`sensed_bounds`' polytope and its inradius per metre of R:
    the octagon with vertices on the circle (2-D, ``cos(pi/8)``), the cube inscribed in the
    ball (3-D, ``1/sqrt(3)``)."""
    if dimension == 2:
        ang = np.arange(8) * np.pi / 4
        return np.stack([np.cos(ang), np.sin(ang)], 1), np.cos(np.pi / 8)
    return np.vstack([np.eye(dimension), -np.eye(dimension)]), 1.0 / np.sqrt(dimension)


def sensing_shortfall(offsets, sensing_radius, agent_radius):
    """How far a template is from ever fitting the area its agents all sense (m), 0 if it can.

    Flown in the template, agent k at ``p + o_k`` senses the polytope of :func:`sensed_bounds`
    (faces n at ``n.(p + o_k) + h``, inradius h = R * inradius); their intersection has, along a
    face normal n, the width ``2 h - w_n`` with ``w_n = max_k n.o_k - min_k n.o_k``, and holding
    the slots widened by ``agent_radius`` r takes ``w_n + 2 r``. Each IRIS region lies in its
    agent's sensed area, so the common region can hold the template only if
    ``w_n <= h - r`` for every n.

    Returns
    -------
    shortfall : float
        ``max_n (w_n + r - h)`` clipped at 0 (m).
    normal : ndarray (D,)
        The face normal where it falls shortest.
    width : float
        The template's width ``w_n`` along it (m).
    least_radius : float
        The least sensing radius R with no shortfall (m).
    """
    offsets = np.atleast_2d(np.asarray(offsets, float))
    N, inradius = _sensing_faces(offsets.shape[1])
    along = offsets @ N.T
    width = along.max(axis=0) - along.min(axis=0)
    k = int(np.argmax(width))
    h = float(sensing_radius) * inradius
    return (max(float(width[k] + agent_radius - h), 0.0), N[k], float(width[k]),
            float((width[k] + agent_radius) / inradius))


def decided_template(flown, voted, *, fallback, feasible, switching):
    """The template a cycle flies or starts a switch to.

    Parameters
    ----------
    flown : str or None
        The template flown until now (None: individual).
    voted : str or None
        What the vote chose (:func:`~zeppelin_swarm.planning.formations.choose`; None: no
        template fits).
    fallback : bool
        The agreed leader is a fallback: the rest of the last checked plan, then its brake.
    feasible : bool
        The cycle has an agreed leader and a region (False: the cycle is a HOLD).
    switching : bool
        A switch is under way (it runs to its end).

    Returns
    -------
    str or None
        - in a HOLD, ``flown``: the agents come to rest on their slots; changing the template
          there would send every agent to a new slot by its own MPC, one by one, instead of by
          the synchronised switch whose constraint (25) is checked before it starts (seen in
          Scenario 2: agents 0.12 m apart);
        - along a fallback flown in formation, ``flown`` when the vote found no template
          (individual flight would trade the checked fallback for unchecked own plans), the
          vote's template otherwise: a switch is checked along the fallback before it starts
          (:func:`switch_check_times`), and a fallback may come exactly from the flown
          template's inability to go on (its navigation function does not reach the next
          target, as the square's in Scenario 2), which only the switch cures;
        - else the vote's choice.
    """
    if switching:
        return flown
    if not feasible:
        return flown
    if fallback and flown is not None and voted is None:
        return flown
    return voted


def switch_check_times(t0, horizon, leader_end, switch_end, fallback, samples=21):
    """Absolute times [s] at which a switch's moving slots must lie in the common region.

    Parameters
    ----------
    t0 : float
        Cycle start [s].
    horizon : float
        The planning horizon [s].
    leader_end : float
        When the agreed leader plan's pieces end [s] (a fallback ends at rest).
    switch_end : float
        When the switch's offsets reach the new template [s].
    fallback : bool
        The agreed leader is a fallback: no later cycle re-plans it, so the switch is checked
        over the whole of it and of the switch, not only over the horizon.
    samples : int
        Samples over the horizon; the longer window keeps their spacing.

    Returns
    -------
    ndarray, (T,)
    """
    end = t0 + horizon
    if fallback:
        end = max(end, leader_end, switch_end)
    n = max(int(samples), int(np.ceil((end - t0) / horizon * (samples - 1))) + 1)
    return np.linspace(t0, end, n)


def least_switch_gap(old, new, samples=41):
    """Least distance [m] between two slots while a switch moves the offsets ``old`` (N, D)
    to ``new`` (N, D) on straight lines, synchronised (``old + s (new - old)``, s in [0, 1]);
    ``inf`` for one slot."""
    old, new = np.asarray(old, float), np.asarray(new, float)
    u = np.linspace(0.0, 1.0, int(samples))
    offs = old[None] + u[:, None, None] * (new - old)[None]
    gaps = np.linalg.norm(offs[:, :, None] - offs[:, None], axis=3)
    gaps[:, np.arange(len(old)), np.arange(len(old))] = np.inf
    return float(gaps.min())


def least_slot_gap(templates, samples=41):
    """Least distance [m] between two slots of any template and of any switch between two
    templates, ``templates`` a sequence of offset arrays (N, D) with the same N."""
    offsets = [np.asarray(t, float) for t in templates]
    return min((least_switch_gap(a, b, samples) for a in offsets for b in offsets),
               default=np.inf)
