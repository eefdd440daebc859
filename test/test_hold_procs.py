"""Hold mode over DDS: follower 2 of hetero4.yaml (an undamped oscillator, x'' = -x + s) and its
plant, with no leader and no in-neighbour running, so the follower holds from its first state.
It must keep the oscillator's output where the hold began (against the spring), not drive it
to the origin as a hold toward a leader at rest (w = 0 for an oscillating leader) did.
ROS_DOMAIN_ID 171 belongs to this file."""
import re

import numpy as np
import pytest

from procs import ROOT, Probe, Swarm

pytestmark = [pytest.mark.multiprocess, pytest.mark.slow]

DOMAIN = 171
SCENARIO = ROOT / 'config' / 'scenarios' / 'hetero4.yaml'
STATE, COMMAND = 'zeppelin_swarm_msgs/msg/AgentState', 'zeppelin_swarm_msgs/msg/InputCommand'
HOLD = 1


def test_oscillator_holds_its_output_where_the_hold_began(tmp_path):
    probe = Probe(DOMAIN)
    probe.record('/uav2/state', STATE, 'sensor')
    probe.record('/uav2/command', COMMAND, 'default')
    with Swarm(DOMAIN, tmp_path) as swarm:
        args = ('-r', '__ns:=/uav2', '-p', f'scenario:={SCENARIO}')
        follower = swarm.start('follower', 'follower', *args)      # first, so that the hold
        probe.spin_until(lambda: 'follower 2 of' in follower.output(), 90,  # begins at x0
                         'the follower up', swarm)
        swarm.start('plant', 'plant', *args)
        probe.spin_until(lambda: 'stopping with the output at' in follower.output()
                         and probe.samples['/uav2/command'], 90,
                         'the follower holding and commanding', swarm)
        y_hold = float(re.search(r'stopping with the output at \[\s*(-?[\d.e+-]+)\]',
                                 follower.output()).group(1))
        n = len(probe.samples['/uav2/state'])
        probe.spin_for(16.0, swarm)                   # the in-process hold settles in ~12 s
        states = probe.samples['/uav2/state'][n:]
        modes = {m.mode for _, m in probe.samples['/uav2/command']}
        assert swarm.stop() == {'plant': 0, 'follower': 0}
    probe.close()
    assert modes == {HOLD}
    assert abs(y_hold + 0.5) < 0.1                    # began at the start, y0 = -0.5
    tail = np.array([m.output[0] for _, m in states[-len(states) // 8:]])
    v = np.array([m.state[1] for _, m in states[-len(states) // 8:]])
    assert np.abs(tail - y_hold).max() < 0.03, (y_hold, tail[-1])
    assert np.abs(v).max() < 0.03
