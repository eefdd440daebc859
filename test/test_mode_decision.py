"""The mode decision of the cycle (planning.modes.decide_mode) as a table: one row per rule.

Each row gives the inputs that differ from an agent flying the square in FORMATION with a
feasible agreed leader, and the decision the rule demands. The two callables are recorded, so
a row also shows what the decision asks of the geometry (``settled`` only when not in
FORMATION, ``start_switch`` only when another template is chosen)."""
from dataclasses import replace

import numpy as np
import pytest

from zeppelin_swarm.planning.formations import Formations, Template
from zeppelin_swarm.planning.modes import ModeInputs, decide_mode, own_plan_hold_reason
from zeppelin_swarm.planning.protocol import Mode, ProposalData, Segment, agreed_proposal

FORMS = Formations([Template('square', np.array([[-0.3, -0.3], [0.3, -0.3], [0.3, 0.3],
                                                  [-0.3, 0.3]])),
                    Template('line', np.array([[-0.45, 0.0], [-0.15, 0.0], [0.15, 0.0],
                                               [0.45, 0.0]]))])
SEGS = (Segment(1.0, np.zeros(2)),)


def proposal(agent_id=2, cost=1.0, feasible=True, segments=SEGS, stop=False):
    return ProposalData(agent_id, 4, 3, cost, feasible, np.zeros((4, 2)), segments, stop)


BASE = ModeInputs(formations=FORMS, upgrade_hold=2, mode=Mode.FORMATION, formation='square',
                  switching=False, agreed=proposal(), has_region=True, common_empty=False,
                  fits=None, streak=(0, 0), stale=False, lost=frozenset())
SWITCH = object()                     # what start_switch hands back when a switch may start

# id, changed inputs, settled, start_switch returns,
#     -> mode, formation, hold reason (substring), switch started, postponed, fallback, stopped,
#        streak (None: unchanged), asked (settled, start_switch)
ROWS = [
    ('formation kept', {}, True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, False, False, None, (0, 0)),
    ('vote keeps the current template while it fits', dict(fits=(True, True)), True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, False, False, (1, 1), (0, 0)),
    ('template switch by priority: the current one no longer fits',
     dict(fits=(False, True)), True, SWITCH,
     Mode.TRANSITION, 'square', None, True, False, False, False, (0, 1), (0, 1)),
    ('a switch that (25) or the region forbids is put off', dict(fits=(False, True)), True,
     None, Mode.FORMATION, 'square', None, False, True, False, False, (0, 1), (0, 1)),
    ('a higher template must fit upgrade_hold votes in a row: one is not enough',
     dict(formation='line', fits=(True, True), streak=(0, 4)), True, SWITCH,
     Mode.FORMATION, 'line', None, False, False, False, False, (1, 5), (0, 0)),
    ('a higher template after upgrade_hold votes in a row',
     dict(formation='line', fits=(True, True), streak=(1, 4)), True, SWITCH,
     Mode.TRANSITION, 'line', None, True, False, False, False, (2, 5), (0, 1)),
    ('no template fits: individual', dict(fits=(False, False), streak=(3, 3)), True, SWITCH,
     Mode.INDIVIDUAL, None, None, False, False, False, False, (0, 0), (0, 0)),
    ('from individual, a template fits again: back to its slot by the own MPC',
     dict(mode=Mode.INDIVIDUAL, formation=None, fits=(False, True)), True, SWITCH,
     Mode.TRANSITION, 'line', None, False, False, False, False, (0, 1), (0, 0)),
    ('after a hold, not settled on the slot: back by the own MPC',
     dict(mode=Mode.HOLD), False, SWITCH,
     Mode.TRANSITION, 'square', None, False, False, False, False, None, (1, 0)),
    ('after a hold, settled on the slot: formation',
     dict(mode=Mode.HOLD), True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, False, False, None, (1, 0)),
    ('a switch under way runs to its end, whatever the vote',
     dict(mode=Mode.TRANSITION, switching=True, fits=(True, False)), True, SWITCH,
     Mode.TRANSITION, 'square', None, False, False, False, False, (1, 0), (0, 0)),
    ('fallback: an infeasible agreed plan with segments is flown, no hold',
     dict(agreed=proposal(cost=np.inf, feasible=False)), True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, True, False, None, (0, 0)),
    ('no adopted leader (infeasible, no segments): hold',
     dict(agreed=proposal(cost=np.inf, feasible=False, segments=())), True, SWITCH,
     Mode.HOLD, 'square', 'no feasible leader plan', False, False, False, False, None, (0, 0)),
    ('no own region: hold', dict(has_region=False), True, SWITCH,
     Mode.HOLD, 'square', 'no region', False, False, False, False, None, (0, 0)),
    ('an empty common region: hold', dict(common_empty=True,
                                          agreed=proposal(feasible=False, segments=())),
     True, SWITCH,
     Mode.HOLD, 'square', 'common region is empty', False, False, False, False, None, (0, 0)),
    ('stale planner: hold where the vehicle is, even with a leader to fly',
     dict(stale=True), True, SWITCH,
     Mode.HOLD, 'square', 'silent for longer than peer_dead', False, False, False, False,
     None, (0, 0)),
    ('stop wins: in formation the slots brake, and no switch starts in a stop',
     dict(agreed=proposal(stop=True), fits=(False, True), lost=frozenset({3})), True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, False, True, (0, 1), (0, 0)),
    ('lost peer: an agent off its slot holds in the stop (no own-MPC flight)',
     dict(mode=Mode.INDIVIDUAL, formation=None, agreed=proposal(stop=True),
          fits=(True, True), lost=frozenset({3})), True, SWITCH,
     Mode.HOLD, None, 'stopped for a lost peer', False, False, False, True, (1, 1), (0, 0)),
    ('paused mission: the same stop, its own reason',
     dict(mode=Mode.HOLD, agreed=proposal(stop=True), paused=True), False, SWITCH,
     Mode.HOLD, 'square', 'mission is paused', False, False, False, True, None, (1, 0)),
    ('a stop a peer proposed: neither lost nor paused here, the hold says so',
     dict(mode=Mode.HOLD, agreed=proposal(stop=True)), False, SWITCH,
     Mode.HOLD, 'square', 'a peer proposed the stop', False, False, False, True, None, (1, 0)),
    ('a stop does not cut a switch under way',
     dict(mode=Mode.TRANSITION, switching=True, agreed=proposal(stop=True),
          lost=frozenset({3})), True, SWITCH,
     Mode.TRANSITION, 'square', None, False, False, False, True, None, (0, 0)),
    ('a stale planner holds even in a stop', dict(stale=True, agreed=proposal(stop=True)),
     True, SWITCH,
     Mode.HOLD, 'square', 'silent for longer than peer_dead', False, False, False, True, None,
     (0, 0)),
    # issue 11: every flown plan a checked one
    ('a hold keeps the template: no agent sent to a new slot by its own MPC',
     dict(agreed=proposal(cost=np.inf, feasible=False, segments=()), fits=(False, True)),
     True, SWITCH,
     Mode.HOLD, 'square', 'no feasible leader plan', False, False, False, False, (0, 1),
     (0, 0)),
    ('a fallback keeps the template rather than individual flight',
     dict(agreed=proposal(cost=np.inf, feasible=False), fits=(False, False)), True, SWITCH,
     Mode.FORMATION, 'square', None, False, False, True, False, (0, 0), (0, 0)),
    ('a fallback does not block the switch the vote chose (checked along all of it)',
     dict(agreed=proposal(cost=np.inf, feasible=False), fits=(False, True)), True, SWITCH,
     Mode.TRANSITION, 'square', None, True, False, True, False, (0, 1), (0, 1)),
    ('at rest on the slots in a hold: the vote\'s switch starts, checked strictly',
     dict(agreed=proposal(cost=np.inf, feasible=False, segments=()), fits=(False, True),
          leader_at_rest=True), True, SWITCH,
     Mode.TRANSITION, 'square', None, True, False, False, False, (0, 1), (1, 1)),
    ('at rest in a hold, the strict check refuses the switch: hold',
     dict(agreed=proposal(cost=np.inf, feasible=False, segments=()), fits=(False, True),
          leader_at_rest=True), True, None,
     Mode.HOLD, 'square', 'no feasible leader plan', False, False, False, False, (0, 1),
     (1, 1)),
    ('at rest in a hold but off the slot: no switch, hold',
     dict(agreed=proposal(cost=np.inf, feasible=False, segments=()), fits=(False, True),
          leader_at_rest=True), False, SWITCH,
     Mode.HOLD, 'square', 'no feasible leader plan', False, False, False, False, (0, 1),
     (1, 0)),
]


@pytest.mark.parametrize('row', ROWS, ids=[r[0] for r in ROWS])
def test_mode_decision_table(row):
    (_, changes, settled, switch_result, mode, formation, reason, started, postponed,
     fallback, stopped, streak, asked) = row
    inputs = replace(BASE, **changes)
    calls = {'settled': [], 'switch': []}

    def is_settled(name):
        calls['settled'].append(name)
        return settled

    def start_switch(name, strict=False):
        calls['switch'].append(name)
        # a switch from a hold (at rest) is checked strictly, any other as before
        assert strict == (inputs.leader_at_rest and not inputs.agreed.adopted)
        return switch_result

    dec = decide_mode(inputs, is_settled, start_switch)
    assert dec.mode == mode
    assert dec.formation == formation
    if reason is None:
        assert dec.hold_reason is None
    else:
        assert dec.mode == Mode.HOLD and reason in dec.hold_reason
    assert (dec.switch is SWITCH) == started and dec.postponed == postponed
    assert dec.fallback == fallback and dec.stopped == stopped
    assert dec.streak == (inputs.streak if streak is None else streak)
    assert (len(calls['settled']), len(calls['switch'])) == asked
    # pure: the same inputs give the same decision
    assert decide_mode(inputs, lambda n: settled, lambda n, strict=False: switch_result) == dec


def test_a_switch_is_asked_for_the_template_the_priority_rule_chose():
    names = []
    decide_mode(replace(BASE, fits=(False, True)), lambda n: True,
                lambda n: names.append(n) or SWITCH)
    assert names == ['line']


def test_a_stop_wins_the_agreement_over_a_cheaper_plan_and_then_the_decision():
    """The agreement (least ``ProposalData.key``) puts a stop before every feasible plan, so
    the agent that lost a peer decides the swarm's mode: no switch starts though the line fits
    better, and an agent off its slot holds."""
    cheap, stop = proposal(agent_id=1, cost=0.1), proposal(agent_id=4, cost=99.0, stop=True)
    agreed = agreed_proposal((cheap, stop))
    assert agreed is stop
    dec = decide_mode(replace(BASE, agreed=agreed, fits=(False, True), lost=frozenset({3})),
                      lambda n: True, lambda n: SWITCH)
    assert dec.stopped and dec.mode == Mode.FORMATION and dec.switch is None
    dec = decide_mode(replace(BASE, mode=Mode.INDIVIDUAL, formation=None, agreed=agreed,
                              lost=frozenset({3})), lambda n: True, lambda n: SWITCH)
    assert dec.mode == Mode.HOLD and 'lost peer' in dec.hold_reason


def test_an_own_mpc_that_finds_nothing_says_where_it_was_going():
    assert own_plan_hold_reason(None) == 'own plan infeasible (individual: no template fits)'
    assert own_plan_hold_reason('line') == 'own plan infeasible (back to a line slot)'


def test_peer_dead_latch_keeps_the_stop_though_the_peer_is_heard_again():
    """The latch row: a peer quiet for longer than ``peer_dead`` stays lost when heard again,
    so the agent keeps proposing a stop (it wins the agreement) and an agent off its slot
    keeps holding; a peer only lost (not dead) and heard again ends the stop."""
    from zeppelin_swarm.planning.liveness import PeerLiveness
    for quiet, still_lost in ((1.0, False), (2.0, True)):        # peer_dead = 1.5 s
        live = PeerLiveness({3}, timeout=0.6, dead=1.5)
        live.start(0.0)
        live.heard(3)
        live.check()
        live.start(quiet)
        live.check()                                            # lost (and dead after 1.5)
        live.start(quiet + 0.25)
        live.heard(3)                                           # back
        lost = live.check()
        assert bool(lost) == still_lost
        agreed = agreed_proposal((proposal(cost=0.1), proposal(agent_id=1, stop=bool(lost))))
        dec = decide_mode(replace(BASE, mode=Mode.HOLD, agreed=agreed, lost=lost),
                          lambda n: False, lambda n: SWITCH)
        assert dec.stopped == still_lost
        assert (dec.mode == Mode.HOLD) == still_lost            # else back by the own MPC
        if not still_lost:
            assert dec.mode == Mode.TRANSITION
