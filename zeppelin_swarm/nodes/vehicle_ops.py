"""The per-agent operation services of a vehicle node (``plant``, ``bridge``), around
:class:`~zeppelin_swarm.agent.ops.VehicleOps` (``docs/operations.md``).

Serves, in the agent's namespace: ``takeoff`` (``zeppelin_swarm_msgs/srv/Takeoff``), ``land``
(``zeppelin_swarm_msgs/srv/Land``), ``emergency_stop`` (``std_srvs/srv/Trigger``); publishes
``ops_state`` (``zeppelin_swarm_msgs/msg/OpsState``, latched) on every change, at 10 Hz while
climbing or descending and at 1 Hz otherwise. The node supplies what its vehicle does on arming,
disarming and the emergency stop (``on_arm(bool)``, ``on_stop()``) and, to have the vehicle held
in place on its model axes outside FLYING (:meth:`VehicleOps.model_reference`), the vehicle's
state on them (``pva_of()``: (3, D) p, v, a, ENU).
"""
import time

from ..agent.ops import HoldLimits, OpsState, VehicleOps, VerticalLimits
from ..ros import convert
from ..ros.topics import QOS, SERVICES, TYPES

__all__ = ['OPS_STATE', 'TAKEOFF', 'LAND', 'TRIGGER', 'declare_ops', 'OpsServer', 'HoldLimits']

OPS_STATE = TYPES['ops_state']
TAKEOFF, LAND, TRIGGER = SERVICES['takeoff'], SERVICES['land'], SERVICES['emergency_stop']


def declare_ops(node, limits):
    """The vehicle-operation parameters; ``limits`` (v, a, j) are the defaults of the
    vertical limits (the scenario's vehicle limits). Returns (VerticalLimits, on_ground,
    height)."""
    v, a, j = limits
    lim = VerticalLimits(
        node.declare('ops_v_max', float(v), 'take-off/landing: vertical speed limit [m/s]',
                     lo=1e-3, hi=20.0),
        node.declare('ops_a_max', float(a), 'take-off/landing: vertical acceleration limit '
                     '[m/s^2]', lo=1e-3, hi=50.0),
        node.declare('ops_j_max', float(j), 'take-off/landing: vertical jerk limit [m/s^3]',
                     lo=1e-3, hi=500.0),
        node.declare('ops_max_height', 10.0, 'highest take-off height accepted [m]', lo=0.1,
                     hi=1000.0))
    on_ground = node.declare('on_ground', False, 'start idle on the ground and wait for a '
                             'take-off (false: start flying at start_height, as before)')
    height = node.declare('start_height', 1.0, 'height [m] of a vehicle that starts flying '
                          '(on_ground false)', lo=0.0, hi=1000.0)
    return lim, on_ground, height


class OpsServer:
    """Services and latched state of one vehicle's :class:`VehicleOps`."""

    def __init__(self, node, agent_id, limits, on_ground, height, on_arm=None, on_stop=None,
                 rate_hz=10.0, frame_id='world', height_of=None, pva_of=None,
                 axes=0, hold_limits=None, vertical_axis=None):
        self.node, self.agent_id, self.frame_id = node, agent_id, frame_id
        self.ops = VehicleOps(limits, ground=0.0, z0=0.0 if on_ground else height,
                              axes=axes if pva_of else 0, hold_limits=hold_limits,
                              vertical_axis=vertical_axis)
        self.pva_of = pva_of            # the vehicle's (3, D) state on its model axes
        if not on_ground:
            self.ops.state, self.ops.message = OpsState.FLYING, f'flying at {height:g} m (started so)'
        self.on_arm, self.on_stop = on_arm, on_stop
        self.height_of = height_of      # measured height [m] (a real vehicle), else the primitive
        self.stopped_at = None          # time.time() of the emergency stop
        self.cls = node.message_class(OPS_STATE)
        self.pub = node.publisher('ops_state', OPS_STATE, QOS['ops_state'])
        node.service('takeoff', TAKEOFF, self._takeoff)
        node.service('land', LAND, self._land)
        node.service('emergency_stop', TRIGGER, self._estop)
        self._last = None
        self._period, self._next = 1.0 / rate_hz, 0.0
        self.publish(time.monotonic())

    def _selected(self, mask):
        return mask == 0 or bool(mask >> (self.agent_id - 1) & 1)

    def _answer(self, response, ok, message):
        response.success, response.message = bool(ok), f'uav{self.agent_id}: {message}'
        if not ok:
            self.node.logger.warn(f'refused: {message}')
        return response

    def _takeoff(self, request, response):
        if not self._selected(request.agent_mask):
            return self._answer(response, False, f'not in agent_mask {request.agent_mask:#x}')
        was_armed = self.ops.armed
        ok, text = self.ops.takeoff(time.monotonic(), request.height, request.duration,
                                    self._pva())
        if ok:
            self.node.logger.info(text)
            if not was_armed and self.on_arm:
                self.on_arm(True)
            self.publish(time.monotonic())
        return self._answer(response, ok, text)

    def _land(self, request, response):
        if not self._selected(request.agent_mask):
            return self._answer(response, False, f'not in agent_mask {request.agent_mask:#x}')
        ok, text = self.ops.land(time.monotonic(), request.duration, self._pva())
        if ok:
            self.node.logger.info(text)
            self.publish(time.monotonic())
        return self._answer(response, ok, text)

    def _pva(self):
        return None if self.pva_of is None else self.pva_of()

    def _estop(self, request, response):
        """Every request applies the stop again (a lost force-disarm is sent once more) and
        republishes STOPPED stamped with the time it was applied."""
        first = self.ops.state != OpsState.STOPPED
        ok, text = self.ops.emergency_stop(time.monotonic())
        if self.on_stop:
            self.on_stop()
        self.stopped_at = time.time()
        if first:
            self.node.logger.warn(f'EMERGENCY STOP: {text}')
        self.publish(time.monotonic(), stamp=self.stopped_at)
        return self._answer(response, ok, text)

    def step(self, t):
        """Advance the vertical reference to monotonic ``t``; publish on change / at the rate.
        Returns ``(z, vz, az)``."""
        before = self.ops.state
        zva = self.ops.step(t)
        if self.ops.state != before:
            self.node.logger.info(self.ops.message)
            if before in (OpsState.LANDING,) and self.on_arm:
                self.on_arm(False)              # landed: disarm
            self.publish(t)
        elif t >= self._next:
            self.publish(t)
        return zva

    def publish(self, t, stamp=None):
        moving = self.ops.state in (OpsState.TAKING_OFF, OpsState.LANDING)
        self._next = t + (self._period if moving else 1.0)     # 1 Hz at rest
        self.pub.publish(self.cls(
            header=convert.header(self.node, time.time() if stamp is None else stamp,
                                  self.frame_id),
            agent_id=self.agent_id, state=int(self.ops.state), armed=self.ops.armed,
            height=float(self.ops.height if self.height_of is None else self.height_of()),
            message=self.ops.message))
