"""``bridge``: the follower's jerk command to a real vehicle, the vehicle's telemetry to ``state``.

Swapping a simulated ``plant`` for a vehicle is a change of one process: ``bridge`` subscribes
``command`` (``zeppelin_swarm_msgs/msg/InputCommand``) and publishes ``state``
(``zeppelin_swarm_msgs/msg/AgentState``, sensor QoS) in the agent's namespace, like ``plant``.
Every ``1 / setpoint_rate_hz`` its timer runs one :class:`~zeppelin_swarm.vehicles.bridge_loop.
BridgeLoop` step: the actuator model of (2) (rate limit r, position limit p) integrates the
command into position/velocity/acceleration references, sent to the vehicle as MAVLink
SET_POSITION_TARGET_LOCAL_NED or Crazyflie full-state setpoints; ``state`` carries the measured
position and velocity (stamped with the vehicle's measurement time), the bridge's own actuator
state, and ``stale`` when the vehicle's heartbeat is older than ``heartbeat_timeout``. With a
mission ``scenario``, a vehicle whose commands stop in flight (its follower died) brakes to rest
at the mission's leader limits, as the simulated ``plant`` does, and its state is ``stale``
meanwhile, so that its planner stops the swarm and rejoins once commands come again.

Parameters are listed by ``declare`` below and in docs/vehicles.md. Example::

    bridge --ros-args -r __ns:=/uav1 -p agent_id:=1 -p link:=udpin:0.0.0.0:14540 \\
        -p arm_on_start:=true -p offboard_on_start:=true
"""
import math
import time

import numpy as np

from ..errors import ParameterError, ZeppelinError
from ..ros import convert
from ..ros.base import exit_on_parameter_error
from .. import scenario
from ..agent.design import agent_model
from ..agent.ops import CommandLossBrake
from ..ros.topics import QOS, TYPES
from ..vehicles.bridge_loop import BridgeConfig, BridgeLoop, uav_axes
from .common import run_node
from .vehicle_ops import HoldLimits, OpsServer, declare_ops

__all__ = ['build', 'main', 'read_limits', 'make_link']

STATE, COMMAND = TYPES['state'], TYPES['command']


def read_limits(scenario_path, agent_id):
    """(D, p, r) of agent ``agent_id`` of a consensus or mission scenario, which must be a UAV
    (19): a consensus follower's own limits, a mission agent's a_max and j_max over the
    mission's D axes (the design the follower flies, :func:`~zeppelin_swarm.agent.design.
    agent_model`)."""
    try:
        model = agent_model(scenario.load(scenario_path), agent_id)
    except ValueError as exc:
        raise ParameterError(f'agent_id: {exc}') from None
    d = model.design
    return uav_axes(d, f'agent {agent_id} of {scenario_path}'), d.p, d.r


def make_link(node, link, P):
    """A MavlinkLink or CrazyflieLink for the ``link`` parameter."""
    # lazy: cflib or pymavlink, whichever link the vehicle needs (each heavy, neither needed
    # by the other kind of vehicle)
    from ..vehicles.crazyflie_link import CrazyflieLink, is_crazyflie_uri
    if is_crazyflie_uri(link):
        return CrazyflieLink(link, log_rate_hz=P['telemetry_rate_hz'],
                             stale_timeout=P['heartbeat_timeout'], stamp_clock=node.now,
                             log=node.logger)
    from ..vehicles.mavlink_link import MavlinkLink, load_signing_key  # lazy: pymavlink
    key = load_signing_key(P['signing_key_file']) if P['signing_key_file'] else None
    return MavlinkLink(link, target_system=P['target_system'],
                       target_component=P['target_component'], autopilot=P['autopilot'],
                       signing_key=key, heartbeat_timeout=P['heartbeat_timeout'],
                       telemetry_rate_hz=P['telemetry_rate_hz'], source_system=P['source_system'], source_component=P['source_component'],
                       stamp_clock=node.now, log=node.logger)


def _declare(node):
    d = node.declare
    P = dict(
        agent_id=d('agent_id', 1, 'id of this agent (AgentState.agent_id)', lo=1),
        link=d('link', 'udpin:0.0.0.0:14540', 'vehicle link: a MAVLink URL (udpin:, udpout:, tcp:, '
               'serial:DEV:BAUD) or a Crazyflie URI (radio://0/80/2M/E7E7E7E701)'),
        scenario=d('scenario', '', 'consensus or mission scenario to take axes, '
                   'position_limit and rate_limit of this agent from (a mission: its D, a_max '
                   'and j_max; "" = the parameters below)'),
        axes=d('axes', 3, 'D of model (19): model axes are the first D ENU axes', lo=1, hi=3),
        position_limit=d('position_limit', 2.0, 'p of (2): acceleration limit [m/s^2]',
                         lo=1e-6, hi=100.0),
        rate_limit=d('rate_limit', 1.0, 'r of (2): jerk limit [m/s^3]', lo=1e-6, hi=1000.0),
        hold_position=d('hold_position', [0.0, 0.0, 1.0],
                        'ENU position [m] held on the axes beyond D (e.g. altitude)'),
        yaw=d('yaw', 0.0, 'heading setpoint [rad, ENU: 0 = east]', lo=-math.pi, hi=math.pi),
        setpoint_rate_hz=d('setpoint_rate_hz', 100.0, 'setpoint and state rate [Hz]',
                           lo=50.0, hi=1000.0),
        telemetry_rate_hz=d('telemetry_rate_hz', 50.0, 'position telemetry rate requested '
                            'from the vehicle [Hz]', lo=1.0, hi=500.0),
        autopilot=d('autopilot', 'px4', 'mode conventions: px4 (OFFBOARD) or ardupilot (GUIDED)'),
        target_system=d('target_system', 1, 'MAVLink system id of the vehicle', lo=1, hi=255),
        target_component=d('target_component', 1, 'MAVLink component of the autopilot',
                           lo=0, hi=255),
        source_system=d('source_system', 1, 'our MAVLink system id', lo=1, hi=255),
        source_component=d('source_component', 191, 'our MAVLink component (191: onboard '
                           'computer)', lo=1, hi=255),
        signing_key_file=d('signing_key_file', '', 'MAVLink 2 signing key file (64 hex digits '
                           'or a passphrase); "" = no signing'),
        heartbeat_timeout=d('heartbeat_timeout', 0.5, 'vehicle silent this long [s]: state stale',
                            lo=0.05, hi=10.0),
        arm_on_start=d('arm_on_start', False, 'arm the vehicle when its heartbeat is heard'),
        offboard_on_start=d('offboard_on_start', False, 'switch to OFFBOARD/GUIDED (after '
                            'prestream_s of setpoints)'),
        prestream_s=d('prestream_s', 1.0, 'setpoints streamed before the mode request [s]',
                      lo=0.0, hi=10.0),
        command_timeout=d('command_timeout', 0.5, 'no command this long [s]: the bridge brakes '
                          '(a mission: its state stale)', lo=0.01, hi=10.0),
        command_hold=d('command_hold', 0.05, 'a mission vehicle flies the newest command this '
                       'long [s], then its failsafe brakes', lo=0.001, hi=10.0),
        frame_id=d('frame_id', 'world', 'header.frame_id of state'),
    )
    if P['autopilot'] not in ('px4', 'ardupilot'):
        exit_on_parameter_error(node.fqn, ParameterError(
            f"autopilot: expected px4 or ardupilot, got {P['autopilot']!r}"))
    if len(P['hold_position']) != 3:
        exit_on_parameter_error(node.fqn, ParameterError('hold_position: expected 3 numbers'))
    return P


def main(args=None):
    return run_node('bridge', args, __doc__, build)


def build(node):
    """The bridge's link, loop, operation services and topics; returns what closes the link and
    reports at exit."""
    P = _declare(node)
    try:
        D, p, r = (read_limits(P['scenario'], P['agent_id']) if P['scenario']
                   else (P['axes'], P['position_limit'], P['rate_limit']))
        link = make_link(node, P['link'], P)
        link.start()
    except ZeppelinError as exc:
        exit_on_parameter_error(node.fqn, exc)
    cfg = BridgeConfig(axes=D, dt=1.0 / P['setpoint_rate_hz'], p=p, r=r,
                       hold_position=tuple(P['hold_position']), yaw=P['yaw'],
                       arm=P['arm_on_start'], offboard=P['offboard_on_start'],
                       prestream_s=P['prestream_s'], command_timeout=P['command_timeout'])
    # a mission vehicle whose commands stop brakes as its peers' slots stop (the plant's rule)
    sc = scenario.load(P['scenario']) if P['scenario'] else None
    failsafe = (CommandLossBrake.of_mission(sc, D, P['command_hold'])
                if sc is not None and sc.kind == 'mission' else None)
    loop = BridgeLoop(cfg, link, failsafe)
    limits, on_ground, height = declare_ops(node, (1.0, p, r))
    # the vertical: beyond the model (D < 3: held at hold_position z, flown by take-off and
    # landing) or the model's z axis (D = 3: the follower's while FLYING, the operations'
    # otherwise). ENU z of the ground: where the vehicle stands at its first telemetry
    # (on_ground), or start_height below the altitude it starts flying at
    vertical = 2 if D == 3 else None
    ground = [None]

    def measured_height():
        tel = link.telemetry
        return math.nan if tel is None or ground[0] is None else tel.position[2] - ground[0]

    def reference_state():
        """The setpoint being flown, (3, D) p, v, a: where take-off and landing start from."""
        if link.telemetry is None:
            return np.full((3, D), math.nan)
        return np.vstack(loop.gen.setpoint())

    ops = OpsServer(node, P['agent_id'], limits, on_ground, height, on_arm=loop.set_armed,
                    on_stop=loop.emergency_stop, frame_id=P['frame_id'],
                    height_of=measured_height, pva_of=reference_state, axes=D,
                    hold_limits=HoldLimits(limits.v_max, p, r), vertical_axis=vertical)
    if D < 3 and not on_ground:             # known now: the held altitude is start_height up
        ground[0] = P['hold_position'][2] - height
        ops.ops.set_ground(ground[0])
    State = node.message_class(STATE)
    pub = node.publisher('state', STATE, QOS['state'])
    command_topic = node.resolve('command')

    def on_command(msg):
        try:
            _, u, _ = convert.command_from_msg(msg, D)
        except convert.BadMessage as exc:
            node.reject(command_topic, str(exc))
            return
        loop.command(u, time.monotonic())

    engaged, failing = [False], [False]

    def tick():
        now = time.monotonic()
        if ground[0] is None and link.telemetry is not None:
            z = float(link.telemetry.position[2])
            ground[0] = z if on_ground else z - height
            ops.ops.set_ground(ground[0])
        z, vz, az = ops.step(now)
        if D < 3 and ground[0] is not None:   # the vertical follows take-off and landing
            loop.hold[2], loop.hold_v[2], loop.hold_a[2] = z, vz, az
        st = loop.step(now, ops.ops.model_reference(now))
        if st is None:
            return
        if st.engaged != engaged[0]:
            engaged[0] = st.engaged
            node.logger.info('vehicle engaged (armed, OFFBOARD/GUIDED): flying the command'
                             if st.engaged else 'vehicle not engaged: references follow it')
        if loop.failing != failing[0]:
            failing[0] = loop.failing
            if failing[0]:
                node.logger.warn(f'no command for {cfg.command_timeout:g} s: the vehicle brakes '
                                 'to rest by itself (failsafe; its state is published stale)')
            else:
                node.logger.info('command received: the follower flies the vehicle again')
        if not (st.new or st.stale):
            return
        pub.publish(convert.agent_state_msg(State, convert.header(node, st.stamp, P['frame_id']),
                                            P['agent_id'], st.x, st.s, st.y, st.stale))

    node.subscription('command', COMMAND, on_command, 'sensor')
    node.timer(cfg.dt, tick)
    node.logger.info(f'bridge: link {P["link"]} ({P["autopilot"]}), D={D}, p={p}, r={r}, '
                     f'{P["setpoint_rate_hz"]:g} Hz')

    def close():
        link.close()
        counts = dict(link.counts)
        node.logger.info(f'bridge: link counts {counts}; commands rejected '
                         f'{node.rejected_count()}; brakes {loop.brakes}; stalls skipped '
                         f'{loop.skipped}')
    return close


if __name__ == '__main__':
    main()
