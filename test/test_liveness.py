"""Peer liveness (planning.liveness.PeerLiveness): heard, lost after peer_timeout, dead after
peer_dead (a latch), and the agent's own staleness, on the cycle clock."""
import numpy as np

from zeppelin_swarm.planning.liveness import PeerLiveness

PERIOD = 0.25


def cycles(live, times, heard=()):
    """Run cycles at ``times``: each starts, hears ``heard`` (ids), finds the lost, decides."""
    out = []
    for t in times:
        live.start(t)
        for j in heard:
            live.heard(j)
        out.append((live.check(), live.dead))
        live.decided()
    return out


def test_a_peer_heard_every_cycle_is_never_lost():
    live = PeerLiveness({2, 3}, timeout=0.6, dead=1.5)
    assert all(lost == frozenset() for lost, _ in cycles(live, np.arange(20) * PERIOD, {2, 3}))


def test_lost_strictly_after_peer_timeout_and_back_when_heard():
    live = PeerLiveness({2, 3}, timeout=0.6, dead=np.inf)
    cycles(live, [0.0, 0.25, 0.5], heard={2, 3})          # 3 last heard in the cycle at 0.5
    for t in (0.75, 1.0, 1.25, 1.5):
        live.start(t)
        live.heard(2)
        lost = live.check()
        assert lost == ({3} if t - 0.5 > 0.6 else set()), t
        live.decided()
    live.start(1.75)
    live.heard(3)                                          # back
    assert live.check() == frozenset() and live.dead == frozenset()


def test_dead_after_peer_dead_is_a_latch():
    live = PeerLiveness({2, 3}, timeout=0.6, dead=1.5)
    cycles(live, [0.0], heard={2, 3})
    found = cycles(live, np.arange(1, 9) * PERIOD, heard={2})       # 3 quiet up to 2.0 s
    assert found[-1] == ({3}, {3})                                   # 2.0 - 0 > 1.5
    assert all(dead == frozenset() for _, dead in found[:-2])        # at 1.75 quiet = 1.75
    # heard again: still lost, still dead
    assert cycles(live, [2.25, 2.5], heard={2, 3}) == [({3}, {3})] * 2


def test_the_first_cycle_starts_every_clock_and_strangers_do_not_count():
    live = PeerLiveness({2}, timeout=0.6)
    live.heard(2)                        # before any cycle: no clock yet, nothing recorded
    live.start(10.0)                     # a late start is no loss
    live.heard(7)                        # not a peer
    assert live.check() == frozenset()
    live.start(10.7)
    assert live.check() == {2}


def test_an_agent_silent_longer_than_peer_dead_is_stale_for_good():
    live = PeerLiveness({2}, timeout=0.6, dead=1.5)
    cycles(live, [0.0, 0.25], heard={2})
    live.start(1.5)                      # 1.25 s since its last decision: not stale
    assert not live.stale
    live.decided()
    live.start(3.25)                     # 1.75 s: it stalled
    assert live.stale
    live.heard(2)
    live.decided()
    live.start(3.5)
    assert live.stale                    # a latch


def test_silent_after_three_cycles_without_news_not_before():
    """PeerLiveness.silent: a peer heard in none of the cycle in progress and the two before it
    (a plan may arrive a cycle late, and two lost in a row are common at 20 % loss)."""
    live = PeerLiveness({2, 3}, timeout=np.inf, dead=np.inf)
    cycles(live, [0.0, 0.25, 0.5], heard={2, 3})          # 3 last heard in the cycle at 0.5
    for t, expected in ((0.75, set()), (1.0, set()), (1.25, {3}), (1.5, {3})):
        live.start(t)
        live.heard(2)
        assert live.silent() == expected, t
        live.decided()
    live.start(1.75)
    live.heard(3)
    live.start(2.0)                                        # heard in the cycle before: not silent
    assert live.silent() == frozenset()


def test_revive_is_the_one_way_out_of_the_dead_latch():
    """A new planner of a dead peer (it announced a new start): neither lost nor dead, its
    clock restarted at the cycle in progress, so it is lost again only after a new timeout."""
    live = PeerLiveness({2, 3}, timeout=0.6, dead=1.5)
    cycles(live, [0.0], heard={2, 3})
    cycles(live, np.arange(1, 9) * PERIOD, heard={2})
    assert live.dead == {3}
    live.start(2.25)
    live.revive(3)
    assert live.check() == frozenset() and live.dead == frozenset()
    live.decided()
    found = cycles(live, [2.5, 2.75, 3.0], heard={2})          # 3 quiet since 2.25
    assert [lost for lost, _ in found] == [frozenset(), frozenset(), {3}]


def test_a_peer_never_heard_is_lost_from_the_second_cycle_but_never_dead():
    """A peer not heard in this agent's first cycle (its planner starts cycling later: across
    hosts with 30 % loss discovery took 5 s longer on some hosts) is lost from the second
    cycle on, without waiting for peer_timeout (so the swarm holds at the start for it), but
    never latched dead: once heard it is back; heard once, then silent, it is dead after
    peer_dead as before. With the timeout off nobody is ever lost."""
    live = PeerLiveness({2, 3}, timeout=0.6, dead=1.5)
    found = cycles(live, np.arange(0, 20) * PERIOD, heard={2})      # 3 silent for 4.75 s
    assert found[0] == (frozenset(), frozenset())
    assert all(f == ({3}, frozenset()) for f in found[1:]), found
    assert live.unheard == {3}
    assert cycles(live, [5.0], heard={2, 3}) == [(frozenset(), frozenset())]
    found = cycles(live, 5.0 + np.arange(1, 9) * PERIOD, heard={2})
    assert found[-1] == ({3}, {3})
    off = PeerLiveness({2, 3}, timeout=np.inf, dead=np.inf)
    assert all(f == (frozenset(), frozenset()) for f in cycles(off, np.arange(5) * PERIOD))
