"""The mode decision of the Section 4.4 cycle (step 5 onwards), a pure function of its inputs.

After the agreement each agent decides, from what it holds at the end of the rounds, which
mode it flies until the next cycle (``Mode``, equal to ``Reference.msg``'s constants):

- FORMATION: law (6) on the shifted output (20) of the agreed virtual leader;
- TRANSITION: a template switch (the moving slots), or the own-MPC flight back to a slot from
  individual flight or a HOLD, until settled there;
- INDIVIDUAL: the own MPC towards the top template's slot, when no template fits;
- HOLD: no region, an empty common region, no adopted leader plan, a stale planner, or a stop
  (a lost peer, a paused mission) for an agent not in formation.

The rules, in the order :func:`decide_mode` applies them:

1. votes (``fits`` given): each template's streak of consecutive fits grows or resets; unless
   a switch is under way or the agreement is a stop, the template is chosen by priority
   (:func:`~zeppelin_swarm.planning.formations.choose`: keep the current one while it fits, a
   higher one after ``upgrade_hold`` fits in a row, else the highest that fits, else none);
2. a switch under way stays TRANSITION; no template: INDIVIDUAL; no template flown yet, or
   not in FORMATION and not settled on the slot: TRANSITION (back by the own MPC); another
   template chosen: the switch starts (TRANSITION) if ``start_switch`` allows it, else it is
   put off (FORMATION, ``postponed``); else FORMATION;
   The template is :func:`~zeppelin_swarm.planning.safety.decided_template` of the vote's:
   a HOLD keeps the flown one (a template changed in a HOLD sent every agent to its new slot
   by its own MPC, one by one, not by the checked switch), and so does a fallback against
   individual flight;
3. the agreed proposal not adopted (no segments) or no own region: HOLD, with the reason --
   unless the leader is at rest, the agent settled on its slot and the vote chose another
   template: then that switch starts if ``start_switch(template, strict=True)`` allows it;
4. a stale planner: HOLD; else a stop agreed, no switch running and not in FORMATION: HOLD
   (in a stop only the slots brake, no own-MPC flight past a vehicle that may stand anywhere),
   except in a stop for a joining planner with no peer lost (agents fly back to their slots).

A fallback (an adopted infeasible proposal: the rest of the last agreed plan, braked) is no
HOLD: the mode logic continues on it, so the leader stays continuous.
"""
from dataclasses import dataclass
from typing import Callable, Optional

from .formations import Formations, choose
from .protocol import Mode, ProposalData
from .safety import decided_template

__all__ = ['ModeInputs', 'ModeDecision', 'decide_mode', 'own_plan_hold_reason']


@dataclass(frozen=True)
class ModeInputs:
    """What an agent holds when it decides a cycle's mode.

    Attributes
    ----------
    formations : Formations
        The templates, in priority order.
    upgrade_hold : int
        Consecutive fits before a higher-priority template replaces the current one.
    mode : Mode
        The mode of the last decided cycle, as flown on the agreed leader (HOLD when the
        follower flies no slot of it: ``CycleMachine._flown_mode``).
    formation : str or None
        The template flown (None: individual).
    switching : bool
        A template switch is under way (it runs to its end).
    agreed : ProposalData
        The agreed leader proposal (``adopted``: feasible, or a fallback with segments;
        ``stop``: a swarm-wide stop).
    has_region : bool
        The agent has an own IRIS region (the leader or the agent is not inside an obstacle).
    common_empty : bool
        The common region of the cycle is empty (only read when ``has_region``).
    fits : tuple of bool or None
        The agreed fits of a vote cycle, one per template (None: no vote this cycle).
    streak : tuple of int
        Consecutive votes each template has fitted, before this cycle.
    stale : bool
        This agent's planner was silent longer than ``peer_dead``.
    lost : frozenset of int
        Peers this agent found lost (the stop's reason in the hold text).
    leader_at_rest : bool
        The agreed leader has no pieces left from t0 and is at rest.
    paused : bool
        This agent's mission is paused (``/mission_paused``; the other reason it proposes a
        stop). A stop neither reason explains was proposed by a peer.
    joining : bool
        The stop is one for a joining planner (this agent's, restarted and holding the peers'
        agreement, or a peer's: ``CycleMachine.join``) and no peer is lost: every peer's plan
        is fresh, so an agent off its slot flies back to it by the own MPC in the stop.
    """
    formations: Formations
    upgrade_hold: int
    mode: Mode
    formation: Optional[str]
    switching: bool
    agreed: ProposalData
    has_region: bool
    common_empty: bool
    fits: Optional[tuple]
    streak: tuple
    stale: bool
    lost: frozenset
    leader_at_rest: bool = False
    paused: bool = False
    joining: bool = False


@dataclass(frozen=True)
class ModeDecision:
    """The outcome of :func:`decide_mode`.

    Attributes
    ----------
    mode : Mode
        The mode to plan for (an own MPC that finds nothing still turns TRANSITION or
        INDIVIDUAL into HOLD: :func:`own_plan_hold_reason`).
    formation : str or None
        The template flown from now on (during a switch: its source, until it ends).
    switch : object or None
        The switch started this cycle (what ``start_switch`` returned), or None.
    postponed : bool
        A switch was wanted and put off.
    streak : tuple of int
        The streaks after this cycle's vote.
    fallback : bool
        The adopted proposal is infeasible (the agreed-then-brake fallback).
    stopped : bool
        The agreement is a swarm-wide stop.
    hold_reason : str or None
        Why the mode is HOLD (None: it is not).
    """
    mode: Mode
    formation: Optional[str]
    switch: object
    postponed: bool
    streak: tuple
    fallback: bool
    stopped: bool
    hold_reason: Optional[str]


def decide_mode(inputs: ModeInputs, settled: Callable[[str], bool],
                start_switch: Callable[[str], object]) -> ModeDecision:
    """The mode of a cycle from its inputs (the rules in the module docstring).

    Parameters
    ----------
    inputs : ModeInputs
    settled : callable ``(template) -> bool``
        The agent is within ``settle_tol`` of its slot of that template and ``settle_speed``
        of the leader's velocity (asked only when not in FORMATION).
    start_switch : callable ``(template) -> switch or None``
        The switch to that template, or None when it must be put off (asked only when another
        template is chosen; it must not change the caller's state).

    Returns
    -------
    ModeDecision
    """
    x = inputs
    adopted = x.agreed.adopted and x.has_region
    stopped = bool(x.agreed.stop)
    target, streak = x.formation, tuple(x.streak)
    if x.fits is not None:
        streak = tuple(n + 1 if ok else 0 for n, ok in zip(streak, x.fits))
        # a switch runs to its end; none starts in a stop (the lost peer's vehicle may stand
        # anywhere near its slot)
        if not x.switching and not stopped:
            target = choose(x.formations, x.formation, x.fits, list(streak), x.upgrade_hold)
    voted = target
    fallback = adopted and not x.agreed.feasible
    target = decided_template(x.formation, voted, fallback=fallback, feasible=adopted,
                              switching=x.switching)
    switch, postponed = None, False
    if x.switching:
        mode = Mode.TRANSITION
    elif target is None:
        mode = Mode.INDIVIDUAL
    elif x.formation is None or (x.mode != Mode.FORMATION and not settled(target)):
        # back to a slot by the own MPC -- from INDIVIDUAL, from a HOLD (which may have
        # stopped the agent anywhere) or still on the way: law (6) alone would fly the agent
        # straight at its slot, through whatever lies between
        mode = Mode.TRANSITION
    elif target != x.formation:
        switch = start_switch(target)
        postponed = switch is None
        mode = Mode.FORMATION if postponed else Mode.TRANSITION
        target = x.formation            # flown until the switch (if started) ends
    else:
        mode = Mode.FORMATION
    hold_reason = None
    if not adopted:
        mode = Mode.HOLD
        hold_reason = ('no region: the leader and the agent are both inside an obstacle'
                       if not x.has_region else 'the common region is empty'
                       if x.common_empty else 'no feasible leader plan from rest')
        if (x.leader_at_rest and voted is not None and voted != x.formation
                and x.formation is not None and not x.switching and not stopped
                and not x.stale and x.has_region and not x.common_empty
                and settled(x.formation)):
            # the swarm rests on its slots and the flown template cannot go on: the switch
            # the vote chose, along the resting leader, checked strictly (no current-fit
            # exception)
            switch = start_switch(voted, strict=True)
            if switch is not None:
                mode, hold_reason = Mode.TRANSITION, None
    if x.stale:
        mode = Mode.HOLD
        hold_reason = ('this planner was silent for longer than peer_dead: holding where the '
                       'vehicle is (land the swarm)')
    elif (stopped and not x.switching and switch is None and mode != Mode.FORMATION
          and not (x.joining and mode == Mode.TRANSITION)):
        # in a stop only the slots brake: no own-MPC flight back to a slot past a vehicle that
        # may stand anywhere
        mode = Mode.HOLD
        hold_reason = ('the swarm is stopped for a lost peer' if x.lost
                       else 'the swarm is stopped (the mission is paused)' if x.paused
                       else 'the swarm is stopped: a peer proposed the stop (it lost a peer or '
                       'its mission is paused)')
    return ModeDecision(mode, target, switch, postponed, streak, fallback, stopped, hold_reason)


def own_plan_hold_reason(formation):
    """Why an agent whose own MPC found nothing holds (``formation``: the template it flies
    back to, None: individual)."""
    return ('own plan infeasible (' + ('individual: no template fits' if formation is None
                                       else f'back to a {formation} slot') + ')')
