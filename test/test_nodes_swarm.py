"""The consensus swarm as 9 OS processes (leader, 4 followers, 4 plants) on hetero4.yaml.

One swarm is flown for the module, the whole experiment in its fixture (so that no test depends
on another's order): tracking for the scenario's duration, then the leader stopped (hold) and
restarted (resume), then SIGINT to every process. The tests check convergence against the
in-process simulator, saturation bounds on the wire, the hold and the resumption, and the clean
exit. Everything is measured from the test's own DDS subscriber (the probe), never from inside
a node.

Where network namespaces can be made (root, :func:`hosts.hosts_missing`) the swarm is spread
over three test hosts, as issue 15 asks: the leader, agents 1-2 and the probe on host 1, agent 3
on host 2, agent 4 on host 3, so the leader's state reaches followers 3 and 4 (and their states
the probe) across the hosts' bridge, discovery by multicast on it. Elsewhere it flies on this
host's loopback. The bars are the same: the outcome across hosts must be the one simulated.
"""
import time

import numpy as np
import pytest

from hosts import Hosts, hosts_missing
from procs import ROOT, Probe, Swarm, by_stamp, check_samples, report_figures
from zeppelin_swarm.core.latency import Propagator
from zeppelin_swarm.ros import convert
from zeppelin_swarm.ros.qos import QosProfile
from zeppelin_swarm.ros.topics import TYPES
from zeppelin_swarm.agent.design import design as design_of
from zeppelin_swarm.scenario.consensus import load_scenario
from zeppelin_swarm.sim import consensus

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

DOMAIN = 31
SCENARIO = ROOT / 'config' / 'scenarios' / 'hetero4.yaml'
T = dict(state=TYPES['state'], command=TYPES['command'], leader=TYPES['leader_state'])
PLANT_HZ = 400.0         # the plant's default rate
#: best effort like the plants' sensor-data writers, but a deep reader history so that a probe
#: starved of CPU on a loaded machine loses fewer samples between two takes
SENSOR_DEEP = QosProfile('sensor-deep', reliable=False, transient_local=False, depth=400)
HOLD_S = 10.0            # how long the swarm is watched holding without its leader
RESUME_S = 6.0           # and tracking again once the leader is back
HOST_OF = {3: 2, 4: 3}   # across hosts: agent -> host (the rest, the leader and the probe: 1)


@pytest.fixture(scope='module')
def design():
    return design_of(load_scenario(SCENARIO))


@pytest.fixture(scope='module')
def fleet(tmp_path_factory, design):
    """The flight: the swarm, its probe, and the times of its phases (see the module doc)."""
    hosts = Hosts('zs31', net='10.233.0') if hosts_missing() is None else None
    if hosts is None:
        probe = Probe(DOMAIN)
    else:
        hosts.up(3)
        with hosts.entered(1):
            probe = Probe(DOMAIN, subnet=True)
    try:
        yield _fly(tmp_path_factory, design, probe, hosts)
    finally:
        probe.close()
        if hosts is not None:
            hosts.down()


def _fly(tmp_path_factory, design, probe, hosts):
    """Start the processes (across ``hosts`` when given) and :func:`_phases`; stop them."""
    N = design.scenario.N
    for i in range(1, N + 1):
        probe.record(f'/uav{i}/state', T['state'], SENSOR_DEEP)
        probe.record(f'/uav{i}/command', T['command'])
    probe.record('/leader_state', T['leader'])
    swarm = Swarm(DOMAIN, tmp_path_factory.mktemp('swarm'))
    epoch = time.time()
    leader_args = ('-p', f'scenario:={SCENARIO}', '-p', f'epoch:={epoch}')

    def host(i):
        return None if hosts is None else f'{hosts.prefix}-{HOST_OF.get(i, 1)}'
    swarm.start('leader', 'leader', *leader_args, netns=host(0))
    for i in range(1, N + 1):
        for node in ('plant', 'follower'):
            swarm.start(f'{node}{i}', node, '-r', f'__ns:=/uav{i}', '-p', f'scenario:={SCENARIO}',
                        netns=host(i))
    try:
        times = _phases(swarm, probe, N, design.scenario, leader_args, host(0))
    except BaseException:
        swarm.stop()
        raise
    codes = swarm.stop()
    where = 'this host' if hosts is None else {f'uav{i}': host(i) for i in range(1, N + 1)}
    print(f'the consensus swarm flew on {where}')
    return dict(swarm=swarm, probe=probe, N=N, codes=codes, where=where, **times)


def _phases(swarm, probe, N, sc, leader_args, leader_host):
    """Track for ``sc.duration``; stop the leader and watch the hold for HOLD_S; restart it and
    watch the resumption for RESUME_S. Returns the phase times (wall clock, s)."""
    MODE_TRACK, MODE_HOLD = 0, 1
    probe.spin_until(lambda: last_mode_is(probe, N, MODE_TRACK), 90,
                     'every follower tracking the leader (first MODE_TRACK command)', swarm)
    t_start = time.time()
    probe.spin_for(sc.duration, swarm)
    t_lost = time.time()
    leader = swarm.procs['leader']
    leader.interrupt()                               # the probe keeps recording meanwhile
    probe.spin_until(lambda: not leader.alive(), 15, 'the leader exiting on SIGINT')
    leader_code = swarm.stop(['leader'])
    probe.spin_until(lambda: last_mode_is(probe, N, MODE_HOLD), 10,
                     'every follower in MODE_HOLD after the leader stopped', swarm)
    t_hold = time.time()
    probe.spin_for(HOLD_S, swarm)
    swarm.start('leader', 'leader', *leader_args, netns=leader_host)
    t_back = time.time()
    probe.spin_until(lambda: last_mode_is(probe, N, MODE_TRACK), 30,
                     'every follower tracking again after the leader came back', swarm)
    t_track = time.time()
    probe.spin_for(RESUME_S, swarm)
    return dict(t_start=t_start, t_lost=t_lost, leader_code=leader_code, t_hold=t_hold,
                t_back=t_back, t_track=t_track)


# -- reading the probe's samples ---------------------------------------------------------------
def states(probe, i, t_from=-np.inf, t_to=np.inf):
    """Stamps (K,), x (K, n), s (K, q), y (K, m) of follower i's state samples in [t_from, t_to]."""
    rows = sorted(((convert.time_of(m.header.stamp), m) for _, m in probe.samples[f'/uav{i}/state']),
                  key=by_stamp)
    rows = [(t, m) for t, m in rows if t_from <= t <= t_to]
    t = np.array([r[0] for r in rows])
    return (t, np.array([r[1].state for r in rows]), np.array([r[1].actuator for r in rows]),
            np.array([r[1].output for r in rows]))


def leader_output(probe, S, Q, t):
    """y_0 = -Q w at the times t (the newest leader sample before each, brought by e^{S tau})."""
    rows = sorted(((convert.time_of(m.header.stamp), np.array(m.w)) for _, m in
                   probe.samples['/leader_state']), key=by_stamp)
    stamps = np.array([r[0] for r in rows])
    prop = Propagator(S, horizon=1.0)
    k = np.clip(np.searchsorted(stamps, t, side='right') - 1, 0, len(rows) - 1)
    return np.array([-Q @ prop(rows[kk][1], tt - rows[kk][0]) for kk, tt in zip(k, t)])


def modes(probe, i, t_from=-np.inf, t_to=np.inf):
    return [m.mode for _, m in probe.samples[f'/uav{i}/command']
            if t_from <= convert.time_of(m.header.stamp) <= t_to]


def last_mode_is(probe, N, mode):
    return all(probe.samples[f'/uav{i}/command']
               and probe.samples[f'/uav{i}/command'][-1][1].mode == mode for i in range(1, N + 1))


def speeds(probe, i, t_from, t_to):
    """|dx/dt| between consecutive state samples (plant steps) in [t_from, t_to]."""
    t, x, _, _ = states(probe, i, t_from, t_to)
    assert t.size > 10, f'follower {i}: {t.size} state samples in [{t_from:.3f}, {t_to:.3f}]'
    dt = np.diff(t)
    ok = dt > 0
    return np.linalg.norm(np.diff(x, axis=0)[ok], axis=1) / dt[ok]


# -- the tests (any order: they read the recorded flight) ------------------------------------
def test_swarm_converges_to_the_simulated_tail_error(fleet, design):
    """y_i - y_0 measured on the wire ends within the scenario tolerance of the simulator's.

    The tail error is max |y_i - y_0| over the scenario's last ``tail`` seconds, measured from the
    moment every follower tracks. Tolerance: the scenario's own ``sim.tolerance`` (0.01), the bar
    it sets for "converged". What separates the two runs is far below it: law (6) is held for
    5 ms (200 Hz) instead of 1 ms, inputs arrive a few hundred microseconds late and are
    compensated by e^{S tau}, and the processes start from a held rest instead of all at t = 0
    (that transient has died out long before the tail).
    """
    probe, N, sc, t_start = fleet['probe'], fleet['N'], design.scenario, fleet['t_start']
    MODE_TRACK = 0
    sim = consensus.simulate(design)
    tail_from, tail_to = t_start + sc.duration - sc.tail, t_start + sc.duration
    coverage = {}
    for i in range(1, N + 1):
        t, _, _, y = states(probe, i, tail_from, tail_to)
        coverage[i] = check_samples(t, tail_from, tail_to, 50, f'follower {i}')
        e = np.linalg.norm(y - leader_output(probe, sc.S, sc.Q, t), axis=1)
        tail_proc = float(e.max())
        tail_sim = sim.per_follower[i - 1]['tail_error_max']
        print(f'follower {i}: tail error {tail_proc:.3g} (processes), {tail_sim:.3g} (simulator)')
        assert abs(tail_proc - tail_sim) <= sc.tolerance, (
            f'follower {i}: tail error {tail_proc:.4g} over the wire, {tail_sim:.4g} simulated')
        tail = modes(probe, i, tail_from, tail_to)
        assert MODE_TRACK in tail and 1 not in tail
    report_figures('test_nodes_swarm: tail sample coverage', followers=coverage,
                   where=fleet['where'])


def test_saturation_bounds_hold_on_the_wire(fleet, design):
    """Every plant keeps its actuator rate |ds/dt| <= r and its applied actuator |sigma_p(s)| <= p.

    The rate bound makes s r-Lipschitz, so |s(t_b) - s(t_a)| <= r (t_b - t_a) holds between any
    two samples, consecutive or not: it is checked on every pair of successive samples the probe
    took, whatever the best-effort stream dropped. The plant's time advances in whole steps
    of 1/400 s, so the time between two samples is that multiple (the float stamps themselves,
    about 1.8e9 s, resolve only ~0.2 us). The applied actuator is recovered from the
    plant state alone, v = B^+ ((x_{k+1} - x_k)/dt - A (x_k + x_{k+1})/2) (W = 0 in hetero4), so
    the position limit is checked from its effect on the vehicle, not from the reported actuator;
    the midpoint rule over up to three 2.5 ms steps is accurate to far better than the 1 %
    allowed, so that check takes the pairs at most three steps apart. How many pairs each check
    had is reported (it drifts with the host's load), not asserted beyond "some".
    """
    probe, N = fleet['probe'], fleet['N']
    pairs = {}
    for i in range(1, N + 1):
        d = design.followers[i - 1]
        t, x, s, _ = states(probe, i)
        dt = np.round(np.diff(t) * PLANT_HZ) / PLANT_HZ
        later = dt > 0
        step = later & (dt <= 3.0 / PLANT_HZ)        # (nearly) consecutive plant steps
        assert step.any(), f'follower {i}: no two state samples within 3 plant steps'
        pairs[i] = dict(rate=int(later.sum()), applied=int(step.sum()))
        rate = np.abs(np.diff(s, axis=0)[later]) / dt[later, None]
        assert rate.max() <= d.r * (1 + 1e-9), (
            f'follower {i}: |ds/dt| = {rate.max():.6g} > r = {d.r}')
        xdot = np.diff(x, axis=0)[step] / dt[step, None]
        xmid = 0.5 * (x[1:] + x[:-1])[step]
        applied = np.linalg.lstsq(d.B, (xdot - xmid @ d.A.T).T, rcond=None)[0].T
        assert np.abs(applied).max() <= d.p * 1.01, (
            f'follower {i}: applied actuator {np.abs(applied).max():.4g} > p = {d.p}')
        cmds = [np.array(m.input) for _, m in probe.samples[f'/uav{i}/command']]
        assert all(np.all(np.isfinite(u)) and u.shape == (d.q,) for u in cmds)
    report_figures('test_nodes_swarm: sample pairs of the saturation checks', followers=pairs)


def test_hold_without_leader_and_resume(fleet, design):
    """Leader gone: every follower holds and its vehicle comes to rest within the actuator limits;
    leader back (same epoch, same trajectory): every follower tracks again and the error falls."""
    probe, N, sc = fleet['probe'], fleet['N'], design.scenario
    MODE_HOLD = 1
    t_lost, t_hold, t_back, t_track = (fleet[k] for k in ('t_lost', 't_hold', 't_back',
                                                           't_track'))
    assert fleet['leader_code'] == {'leader': 0}
    for i in range(1, N + 1):
        d = design.followers[i - 1]
        start = speeds(probe, i, t_lost - 1.0, t_hold + 0.5).max()
        end = speeds(probe, i, t_hold + HOLD_S - 1.0, t_hold + HOLD_S).max()
        print(f'follower {i}: speed {start:.3g} when the hold began, {end:.3g} after {HOLD_S:g} s')
        assert end <= 0.25 * start, (f'follower {i}: speed {end:.3g} after {HOLD_S} s of hold, '
                                     f'{start:.3g} when it began: not coming to rest')
        held = [np.array(m.input) for _, m in probe.samples[f'/uav{i}/command']
                if m.mode == MODE_HOLD and convert.time_of(m.header.stamp) >= t_hold]
        assert held and max(np.abs(u).max() for u in held) <= d.r * (1 + 1e-12)
    for i in range(1, N + 1):
        def error(t0, t1):
            t, _, _, y = states(probe, i, t0, t1)
            return np.linalg.norm(y - leader_output(probe, sc.S, sc.Q, t), axis=1).mean()
        early = error(t_back, t_track + 1.0)
        late = error(t_track + RESUME_S - 1.0, t_track + RESUME_S)
        print(f'follower {i}: mean error {early:.3g} on resuming, {late:.3g} {RESUME_S:g} s later')
        assert late < early, f'follower {i}: error {early:.3g} -> {late:.3g} after resuming'
        assert 1 not in modes(probe, i, t_track + 0.5, t_track + RESUME_S)


def test_every_process_exits_0_on_sigint(fleet):
    codes = fleet['codes']
    assert len(codes) == 2 * fleet['N'] + 1
    assert codes == {label: 0 for label in codes}, codes
