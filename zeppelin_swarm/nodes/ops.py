"""``ops`` node: the swarm-wide operation services (``/all/...``) over the agents' own ones.

One per swarm (``docs/operations.md``). For every agent ``N`` of the ``scenario`` it calls the
vehicle's ``/uavN/takeoff``, ``/uavN/land`` and ``/uavN/emergency_stop`` (served by its
``plant`` or ``bridge``) and reads ``/uavN/ops_state`` and ``/uavN/state``. It serves:

- ``/all/takeoff`` (``zeppelin_swarm_msgs/srv/Takeoff``), ``/all/land`` (``.../Land``): the
  agents of ``agent_mask`` (0: all), every call in parallel; success when every one succeeded,
  the message joins their answers. ``land`` is refused while the mission runs (abort it);
- ``/all/emergency_stop`` (``std_srvs/srv/Trigger``): every agent at once, then the mission
  is paused for good; answered when every vehicle has answered (stopped);
- ``/all/start``: publishes the epoch (now + ``start_delay``) on ``/mission_start``
  (``builtin_interfaces/msg/Time``, latched), which planners started with
  ``wait_for_start:=true`` fly from; refused unless every agent is flying;
- ``/all/pause`` / ``/all/resume``: ``/mission_paused`` (``std_msgs/msg/Bool``, latched) true /
  false; while paused every planner proposes a stop, so the swarm brakes on its checked stop
  primitives and holds;
- ``/all/abort``: pause, wait until every flying vehicle has been slower than ``rest_speed``
  for ``rest_hold`` seconds, then land them all (``land_duration``).
"""
import math
import sys

import numpy as np

from ..agent.ops import OpsState
from ..errors import ZeppelinError
from .common import fail, load_scenario_file, rejected_summary, run_node
from ..ros.topics import MISSION_PAUSED, MISSION_START, QOS, SERVICES, TYPES
from .vehicle_ops import LAND, OPS_STATE, TAKEOFF, TRIGGER

__all__ = ['OpsNode', 'build', 'main', 'ALL']

ALL = '/all'
STATE = TYPES['state']


def scenario_ids(node, path):
    """Agent ids of a mission or consensus scenario (exits 2 on a bad file)."""
    sc = load_scenario_file(node, path)
    return (list(sc.ids) if sc.kind == 'mission' else [f.id for f in sc.followers]), sc


class OpsNode:
    """The /all/ services and the mission phase (waiting, running, paused, aborting, ...)."""

    def report(self):
        """The exit line: the messages refused."""
        self.node.logger.info(rejected_summary(self.node))

    def __init__(self, node):
        self.node = node
        path = node.declare('scenario', None, 'mission or consensus scenario file: its agent '
                            'ids are the swarm', kind='str')
        self.start_delay = node.declare('start_delay', 1.0, '/all/start: the epoch is this long '
                                        'after the request [s]', lo=0.0, hi=60.0)
        self.rest_speed = node.declare('rest_speed', 0.05, '/all/abort: land once every flying '
                                       'vehicle is slower than this [m/s]', lo=1e-3, hi=10.0)
        self.rest_hold = node.declare('rest_hold', 1.0, '/all/abort: ... and has stayed so for '
                                      'this long [s] (a vehicle passing through a low speed '
                                      'while it brakes is not at rest)', lo=0.0, hi=60.0)
        self._slow_since = None
        self.land_duration = node.declare('land_duration', 0.0, '/all/abort: duration of the '
                                          'landing [s] (0: as fast as the limits allow)',
                                          lo=0.0, hi=600.0)
        self.call_timeout = node.declare('call_timeout', 2.0, 'an agent that does not answer '
                                         'within this [s] counts as failed', lo=0.01, hi=60.0)
        self.ids, _ = scenario_ids(node, path)
        if max(self.ids) > 32:
            fail(node, ZeppelinError(f'scenario: agent ids above 32 do not fit an agent_mask '
                                     f'({path})'))
        self.phase = 'waiting'          # waiting, running, paused, aborting, landed, stopped
        self.ops, self.speed = {}, {}
        self.cli = {}
        for i in self.ids:
            ns = f'/uav{i}'
            self.cli[i] = dict(takeoff=node.client(f'{ns}/takeoff', TAKEOFF),
                               land=node.client(f'{ns}/land', LAND),
                               emergency_stop=node.client(f'{ns}/emergency_stop', TRIGGER))
            node.subscription(f'{ns}/ops_state', OPS_STATE,
                              lambda m, i=i: self.ops.__setitem__(i, m), 'latched')
            # read only by the 20 Hz abort timer: no wake-up per sample (4 x the control rate)
            node.subscription(f'{ns}/state', STATE, lambda m, i=i: self._on_state(i, m),
                              'sensor', wake=False)
        self.start_pub = node.publisher(MISSION_START, TYPES['mission_start'], QOS['mission_start'])
        self.pause_pub = node.publisher(MISSION_PAUSED, TYPES['mission_paused'], QOS['mission_paused'])
        self.Bool = node.message_class(TYPES['mission_paused'])
        self.pause_pub.publish(self.Bool(data=False))
        for name, handler in (
                ('takeoff', self._takeoff), ('land', self._land), ('emergency_stop', self._estop),
                ('start', self._start), ('pause', self._pause), ('resume', self._resume),
                ('abort', self._abort)):
            node.service(f'{ALL}/{name}', SERVICES[name], handler)
        node.timer(0.05, self._abort_step)
        node.logger.info(f'ops for agents {self.ids}: services {ALL}/takeoff, land, '
                         'emergency_stop, start, pause, resume, abort')

    # -- inputs ----------------------------------------------------------------------------
    def _on_state(self, i, msg):
        n = len(msg.state)
        self.speed[i] = float(np.linalg.norm(np.asarray(msg.state[n // 2:], float))) \
            if n % 2 == 0 else math.nan

    def _selected(self, mask):
        """(ids, None) for ``agent_mask``, or (None, why not)."""
        if mask == 0:
            return list(self.ids), None
        wanted = [k + 1 for k in range(32) if mask >> k & 1]
        unknown = sorted(set(wanted) - set(self.ids))
        if unknown:
            return None, (f'unknown agent(s) {unknown} in agent_mask {mask:#x} (agents: '
                          f'{self.ids})')
        return wanted, None

    def _state_of(self, i):
        msg = self.ops.get(i)
        return None if msg is None else OpsState(msg.state)

    # -- per-agent fan-out -------------------------------------------------------------------
    async def _each(self, ids, kind, build):
        """Call ``kind`` on every agent of ``ids`` in parallel; (all ok, joined messages).
        An agent whose service is not there, or does not answer within ``call_timeout``,
        counts as a failure named in the message."""
        futures, lines, ok = [], [], True
        for i in ids:
            cli = self.cli[i][kind]
            if not cli.service_is_ready():
                ok = False
                lines.append(f'uav{i}: {cli.name} is not available')
                continue
            futures.append((i, cli.call_async(build(cli))))

        def expire():
            timer.cancel()
            for _, future in futures:
                if not future.done():
                    future.set_result(None)
        timer = self.node.timer(self.call_timeout, expire)
        for i, future in futures:
            reply = await future
            if reply is None:
                ok = False
                lines.append(f'uav{i}: no answer within {self.call_timeout:g} s')
            else:
                ok = ok and reply.success
                lines.append(reply.message)
        timer.cancel()
        return ok, '; '.join(lines)

    def _answer(self, response, ok, message):
        response.success, response.message = bool(ok), message
        if ok:                     # one call site per severity (rclpy refuses one for two)
            self.node.logger.info(message)
        else:
            self.node.logger.warn('refused: ' + message)
        return response

    # -- services ----------------------------------------------------------------------------
    async def _takeoff(self, request, response):
        ids, why = self._selected(request.agent_mask)
        if why:
            return self._answer(response, False, f'take-off refused: {why}')
        if self.phase == 'stopped':
            return self._answer(response, False, 'take-off refused: the swarm is emergency '
                                'stopped')
        ok, text = await self._each(ids, 'takeoff', lambda c: c.Request(
            height=request.height, duration=request.duration, agent_mask=0))
        return self._answer(response, ok, text)

    async def _land(self, request, response):
        ids, why = self._selected(request.agent_mask)
        if why:
            return self._answer(response, False, f'landing refused: {why}')
        if self.phase == 'running':
            return self._answer(response, False, 'landing refused: the mission is running '
                                f'(call {ALL}/abort: it stops the swarm, then lands it)')
        ok, text = await self._each(ids, 'land', lambda c: c.Request(
            duration=request.duration, agent_mask=0))
        return self._answer(response, ok, text)

    async def _estop(self, request, response):
        self.phase = 'stopped'
        ok, text = await self._each(self.ids, 'emergency_stop', lambda c: c.Request())
        self.pause_pub.publish(self.Bool(data=True))        # and the planners stop proposing
        return self._answer(response, ok, 'EMERGENCY STOP: ' + text)

    def _start(self, request, response):
        if self.phase != 'waiting':
            return self._answer(response, False, f'start refused: the mission is {self.phase}')
        not_flying = [f'uav{i} is ' + ('silent (no ops_state)' if self._state_of(i) is None
                                      else self._state_of(i).name.lower().replace('_', ' '))
                      for i in self.ids if self._state_of(i) != OpsState.FLYING]
        if not_flying:
            return self._answer(response, False, 'start refused: ' + ', '.join(not_flying)
                                + f' (take off first: {ALL}/takeoff)')
        epoch = self.node.now() + self.start_delay
        self.start_pub.publish(self.node.stamp(epoch))
        self.phase = 'running'
        return self._answer(response, True, f'mission starts at epoch {epoch:.3f} (in '
                            f'{self.start_delay:g} s)')

    def _pause(self, request, response):
        if self.phase != 'running':
            return self._answer(response, False, f'pause refused: the mission is {self.phase}')
        self.pause_pub.publish(self.Bool(data=True))
        self.phase = 'paused'
        return self._answer(response, True, 'pausing: the swarm brakes to rest and holds')

    def _resume(self, request, response):
        if self.phase != 'paused':
            return self._answer(response, False, f'resume refused: the mission is {self.phase}')
        self.pause_pub.publish(self.Bool(data=False))
        self.phase = 'running'
        return self._answer(response, True, 'resuming the mission')

    def _abort(self, request, response):
        if self.phase not in ('running', 'paused', 'waiting'):
            return self._answer(response, False, f'abort refused: the mission is {self.phase}')
        self.pause_pub.publish(self.Bool(data=True))
        self.phase, self._slow_since = 'aborting', None
        return self._answer(response, True, 'aborting: the swarm brakes to rest, holds, then '
                            'lands')

    def _abort_step(self):
        """While aborting: land every flying vehicle once all of them are at rest."""
        if self.phase != 'aborting':
            return
        flying = [i for i in self.ids if self._state_of(i) == OpsState.FLYING]
        if any(not self.speed.get(i, math.inf) < self.rest_speed for i in flying):
            self._slow_since = None
            return
        now = self.node.now()
        if self._slow_since is None:
            self._slow_since = now
        if now - self._slow_since < self.rest_hold:
            return
        self.phase = 'landing'
        self.node.logger.info(f'abort: at rest; landing {flying}')
        for i in flying:
            c = self.cli[i]['land']
            c.call_async(c.Request(duration=self.land_duration, agent_mask=0))


def build(node):
    """Set up the swarm operations node on ``node``; returns its exit report."""
    return OpsNode(node).report


def main(args=None):
    return run_node('ops', args, __doc__, build)


if __name__ == '__main__':
    sys.exit(main())
