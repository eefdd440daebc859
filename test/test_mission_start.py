"""Agreeing on a mission's start without an orchestrator (``/mission_starts``,
:func:`~zeppelin_swarm.planning.protocol.agreed_epoch`), and what the start scripts read from a
scenario file.

The defining property of the agreement: every agent that has received the same set of starts
(its own included) computes the same epoch, whatever the order the starts came in, and nobody
decides before every agent's start is in (or an operator has spoken). Checked on seeded random
sets of starts and arrival orders.
"""
import itertools
import subprocess
import sys

import numpy as np
import pytest

from zeppelin_swarm.planning.protocol import OPERATOR, StartData, agreed_epoch
from zeppelin_swarm.ros import convert
from zeppelin_swarm.ros.idl import struct_class

from procs import ROOT


def _header():
    return struct_class('std_msgs/msg/Header')(frame_id='world')


def test_every_agent_agrees_on_the_earliest_start_once_all_are_in():
    rng = np.random.default_rng(18)
    for _ in range(50):
        ids = sorted(rng.choice(np.arange(1, 20), size=int(rng.integers(1, 7)), replace=False))
        starts = [StartData(int(i), 'm', 1.7e9 + float(rng.uniform(0, 600))) for i in ids]
        # duplicates (a restarted planner re-sends) and strangers (another mission's ids)
        starts += [StartData(int(ids[0]), 'm', starts[0].epoch + 5.0),
                   StartData(99, 'm', 1.0)]
        want = min(s.epoch for s in starts if s.agent_id in ids)
        for _ in range(4):
            order = [starts[k] for k in rng.permutation(len(starts))]
            seen = []
            for k, s in enumerate(order):
                seen.append(s)
                got = agreed_epoch(seen, ids)
                if {x.agent_id for x in seen} >= set(ids):
                    assert got == min(x.epoch for x in seen if x.agent_id in ids)
                else:
                    assert got is None          # nobody decides with an agent missing
            assert agreed_epoch(order, ids) == want


def test_an_operator_start_wins():
    agents = [1, 2, 3]
    starts = [StartData(1, 'm', 100.0), StartData(OPERATOR, 'm', 250.0)]
    for perm in itertools.permutations(starts):
        assert agreed_epoch(list(perm), agents) == 250.0        # without agents 2 and 3
    starts.append(StartData(OPERATOR, 'm', 240.0))
    assert agreed_epoch(starts, agents) == 240.0                # the earliest operator start


def test_mission_start_message_round_trip_and_bad_epoch():
    data = StartData(3, 'paper_scenario2', 1_797_476_002.306)
    msg = convert.start_msg(struct_class, _header(), data)
    back = convert.start_from_msg(type(msg).deserialize(msg.serialize()))
    assert (back.agent_id, back.mission) == (3, 'paper_scenario2')
    assert abs(back.epoch - data.epoch) < 1e-6
    unset = struct_class('zeppelin_swarm_msgs/msg/MissionStart')(agent_id=1, mission='m')
    with pytest.raises(convert.BadMessage, match='epoch'):
        convert.start_from_msg(unset)


def _describe(*args):
    return subprocess.run([sys.executable, '-m', 'zeppelin_swarm.nodes.scenario_ids', *args],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)


def test_scenario_ids_describe_both_kinds():
    from zeppelin_swarm.scenario import load
    s2 = load(ROOT / 'config/scenarios/paper_scenario2.yaml')
    res = _describe('--describe', 'config/scenarios/paper_scenario2.yaml')
    assert res.returncode == 0 and res.stdout.split() == \
        ['mission', repr(float(s2.control_rate))] + [str(i) for i in s2.ids]
    res = _describe('--describe', 'config/scenarios/hetero4.yaml')
    assert res.returncode == 0 and res.stdout.split() == ['consensus', '-', '1', '2', '3', '4']
    res = _describe('config/scenarios/hetero4.yaml')
    assert res.stdout.split() == ['1', '2', '3', '4']
    res = _describe('--describe', 'no/such.yaml')
    assert res.returncode == 2 and 'no/such.yaml' in res.stderr and len(res.stderr.splitlines()) == 1


def test_bridge_limits_of_a_mission_agent():
    """The bridge flies a mission agent with the mission's D, a_max (p) and j_max (r)."""
    from zeppelin_swarm.errors import ParameterError
    from zeppelin_swarm.nodes.bridge import read_limits
    from zeppelin_swarm.scenario import load
    path = ROOT / 'config/scenarios/paper_scenario2.yaml'
    sc = load(path)
    for i in sc.ids:
        assert read_limits(path, i) == (sc.dimension, sc.a_max, sc.j_max)
    with pytest.raises(ParameterError, match='agent_id'):
        read_limits(path, max(sc.ids) + 1)


@pytest.mark.multiprocess
@pytest.mark.slow
def test_planners_started_one_by_one_agree_on_one_epoch(tmp_path):
    """Scenario 2's four planners as processes, started one after another (each once the
    previous one runs), no orchestrator and no epoch given: each logs the same agreed epoch,
    reached from all four starts, the last one from the latched starts of the first three.
    (No plants: nobody cycles; the agreement comes before that. Domain 146.)"""
    import re
    from procs import Swarm, wait_until
    path = ROOT / 'config/scenarios/paper_scenario2.yaml'
    agreed = re.compile(r'mission start agreed: epoch ([0-9.]+) \(from (\d+) start')
    with Swarm(146, tmp_path) as swarm:
        for i in (3, 1, 4, 2):
            swarm.start(f'planner{i}', 'planner', '-r', f'__ns:=/uav{i}', '-p', f'scenario:={path}')
            wait_until(lambda: 'epoch agreed on /mission_starts' in swarm.procs[f'planner{i}'].output(),
                       120, f'planner {i} running', swarm)
        wait_until(lambda: all(agreed.search(p.output()) for p in swarm.procs.values()), 60,
                   'every planner agreeing on the start', swarm)
        found = {k: agreed.search(p.output()).groups() for k, p in swarm.procs.items()}
        first = re.search(r'\[([0-9.]+)\] \[uav3\.planner\]: planner 3 of',
                          swarm.procs['planner3'].output())
        codes = swarm.stop()
    assert set(codes.values()) == {0}, codes
    assert len({epoch for epoch, _ in found.values()}) == 1, found
    assert all(n == '4' for _, n in found.values()), found
    # the earliest start wins: planner 3's, taken just before it logged that it runs (the
    # others started after that line)
    epoch, t3 = float(found['planner3'][0]), float(first.group(1))
    assert t3 - 5.0 < epoch <= t3, (epoch, t3)
