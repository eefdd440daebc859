"""The round scheduler (agent.rounds): the one driver of the cycle's rounds that the planner
node, the mission simulator and the tests share. Arrival order does not matter (early payloads
are buffered), a round closes at its deadline on the clock passed in and leaves the silent
peer out, and a payload late for its round but not its phase is merged."""
import numpy as np

from test_cycle import RING, WORLD, make, on_slots
from zeppelin_swarm.agent.rounds import RoundScheduler, run_cycle


def _same_reference(a, b):
    return (a.mode == b.mode and a.formation == b.formation and a.start_time == b.start_time
            and np.array_equal(a.start, b.start) and len(a.segments) == len(b.segments)
            and all(x.duration == y.duration and np.array_equal(x.jerk, y.jerk)
                    for x, y in zip(a.segments, b.segments)))


def test_any_arrival_order_decides_what_the_lock_step_decides():
    """Payloads delivered one at a time in a seeded random order (a neighbour's next round can
    arrive before the round it follows has closed here: it is buffered) end every cycle exactly
    as the lock-step driver does."""
    rng = np.random.default_rng(4)
    lock, _ = make(cost_of=lambda i: 1.0 + 0.1 * i)
    loose, _ = make(cost_of=lambda i: 1.0 + 0.1 * i)
    sched = {i: RoundScheduler(ap) for i, ap in loose.items()}
    hears = {i: [j for j in RING if i in RING[j]] for i in RING}      # out-neighbours
    buffered = 0
    for c in range(6):
        t0 = 0.25 * c
        want = run_cycle(lock, c, t0, on_slots(lock, t0), WORLD.obstacle_vertices)
        states = on_slots(loose, t0)
        queue = [(i, s.start(c, t0, states[i], WORLD.obstacle_vertices))
                 for i, s in sched.items()]
        while queue:
            i, payload = queue.pop(int(rng.integers(len(queue))))
            for j in hears[i]:
                buffered += sched[j].receive(i, payload) == 'buffered'
                while sched[j].due():
                    out = sched[j].close()
                    if out is not None:
                        queue.append((j, out))
        assert not any(s.busy for s in sched.values())
        for i, s in sched.items():
            for j in sched:
                if j != i:
                    loose[j].receive_plan(i, s.machine.plan)
        for i in RING:
            assert _same_reference(want[i], loose[i].reference), (c, i)
    assert buffered > 0                          # the order did run ahead of some rounds


def test_a_round_closes_at_its_deadline_and_a_late_payload_of_its_phase_is_merged():
    planners, _ = make()
    now = [0.0]
    s = RoundScheduler(planners[2], clock=lambda: now[0],
                       deadline=lambda cycle, k, opened: opened + 0.1)
    others = {i: RoundScheduler(ap) for i, ap in planners.items() if i != 2}
    states = on_slots(planners, 0.0)
    s.start(0, 0.0, states[2], WORLD.obstacle_vertices)
    outs = {i: o.start(0, 0.0, states[i], WORLD.obstacle_vertices) for i, o in others.items()}
    assert s.machine.missing() == {1} and not s.due()           # agent 2 hears agent 1 only
    now[0] = 0.05
    assert not s.due()
    now[0] = 0.1
    assert s.due()                                          # the deadline, on the given clock
    s.close()
    assert s.round == 1 and s.deadline == 0.2
    assert s.receive(1, outs[1]) == 'merged'               # round 0 is of the same phase
    assert s.late == 1 and planners[2].merged_late == 1
    s.abandon()
    # idle between cycles everything is kept for the next cycle, whose start drops the old
    assert not s.busy and s.receive(1, outs[1]) == 'buffered'
    s.start(1, 0.25, on_slots(planners, 0.25)[2], WORLD.obstacle_vertices)
    assert all(cycle >= 1 for cycle, _ in s.buffer)


def test_a_payload_late_for_its_cycle_still_shows_the_sender_runs():
    """A payload of a cycle already over is dropped ('late'), but its sender's planner runs:
    the liveness hears it (at 30 % loss across hosts every payload of a peer came after its
    round for a second, and the peer was found lost for that)."""
    planners, _ = make(peer_timeout=0.6)
    live = planners[2].liveness
    s = RoundScheduler(planners[2])
    other = RoundScheduler(planners[1])
    old = other.start(0, 0.0, on_slots(planners, 0.0)[1], WORLD.obstacle_vertices)
    s.start(0, 0.0, on_slots(planners, 0.0)[2], WORLD.obstacle_vertices)
    s.abandon()
    for c in range(1, 5):                             # agent 1 heard of in none of these
        s.start(c, 0.25 * c, on_slots(planners, 0.25 * c)[2], WORLD.obstacle_vertices)
        if c < 4:
            s.abandon()
    assert 1 in live.check()
    assert s.receive(1, old) == 'late'                # cycle 0's round 0, long over
    assert 1 not in live.check()
