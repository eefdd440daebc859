"""``MissionSim(partition=...)``: an agent cut off from the others, as a test host whose link is
down (``test_hosts.py``), in one process; ``zeppelin-swarm mission --partition`` and ``bench
partitions`` fly it."""
from dataclasses import replace

import pytest

from zeppelin_swarm import cli
from zeppelin_swarm.scenario.mission import load_mission
from zeppelin_swarm.sim.mission import MissionSim

SC1 = 'config/scenarios/paper_scenario1.yaml'


class Decisions:
    """A recorder that keeps, per decided cycle, ``(t0, agent, peers lost, stop agreed)``."""

    def __init__(self):
        self.rows = []

    def payload(self, *args):
        pass

    def control(self, *args):
        pass

    def decided(self, t0, agent, cycle_s):
        ap = agent.machine
        self.rows.append((t0, agent.id, set(ap.liveness.lost), bool(ap.agreed.stop)))


def test_a_partition_cuts_every_peer_message_across_it_until_it_ends():
    """Agent 4 cut off from 3 to 6 s: nobody is lost before; from ``peer_timeout`` (1 s) after
    the cut until it ends agent 4 has lost every peer, every other agent has lost agent 4 and
    nobody else (each side still hears itself), and all agree on a stop; a cycle after the
    heal nobody is lost and the swarm flies on."""
    sc = replace(load_mission(SC1), duration=8.0, peer_dead=6.0)
    rec = Decisions()
    m = MissionSim(sc, partition=([4], 3.0, 6.0), recorder=rec).run()
    cut_known = 3.0 + sc.peer_timeout
    assert any(cut_known <= t0 < 6.0 for t0, *_ in rec.rows)
    for t0, i, lost, stop in rec.rows:
        if t0 < 3.0 or t0 >= 6.25:
            assert lost == set() and not stop, (t0, i, lost, stop)
        elif cut_known <= t0 < 6.0:
            assert lost == ({1, 2, 3} if i == 4 else {4}) and stop, (t0, i, lost, stop)
    assert m['min_inter_agent_distance'] >= m['separation_required'], m


def test_mission_partition_option_refuses_what_it_cannot_fly(capsys):
    """``--partition`` with a bad form, an agent not in the file, every agent, or T2 <= T1:
    exit 2, one line naming the option."""
    for arg in ('4', '4@9', 'x@1-2', '9@1-2', '1,2,3,4@1-2', '4@3-2'):
        with pytest.raises(SystemExit) as stop:
            cli.main(['mission', SC1, '--partition', arg])
        err = capsys.readouterr().err.strip().splitlines()
        assert stop.value.code == 2, (arg, err)
        assert '--partition' in err[-1] and not any('Traceback' in x for x in err), (arg, err)
