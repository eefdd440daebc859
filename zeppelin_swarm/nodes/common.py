"""What the nodes share: the life of a node process (:func:`run_node`), their scenario
parameters, the agent's design, validated inputs and loop timing. No mathematics here (that is :mod:`zeppelin_swarm.core`) and no message
layouts (that is :mod:`zeppelin_swarm.ros.convert`).
"""
import math
import re
import time

import numpy as np

from .. import scenario
from ..agent.design import agent_model, design
from ..errors import ZeppelinError
from ..ros import convert, node_api
from ..ros.base import exit_on_parameter_error

__all__ = ['run_node', 'run_nodes', 'declare_scenario', 'declare_agent_id', 'load_scenario_file',
           'load_design', 'load_agent_model', 'Latest', 'LoopClock', 'FollowerOutput', 'fail',
           'rejected_summary']


_UAV_NS = re.compile(r'^/uav([1-9][0-9]*)$')


def run_node(name, args, doc, build):
    """The life of a node process, the ``main(args)`` of every node: create the node ``name``
    from ``args`` (``--ros-args``; ``doc`` is its ``--help``), let ``build(node)`` set up its
    work, spin until SIGINT/SIGTERM, then call what ``build`` returned (its exit report and
    clean-up; None: nothing), also when spinning ended by an exception. Exit status 0 (a bad
    parameter has exited 2 inside ``build``)."""
    return run_nodes([(name, args, doc, build)])


def run_nodes(specs, check=None):
    """:func:`run_node` for several nodes in one process (a container): ``specs`` is a list of
    ``(name, args, doc, build)``; each node is created and built in turn (``check(node, name)``,
    when given, sees each one first: e.g. refusing a name taken), then all spin together, and their
    exit reports run last node first."""
    nodes, at_exits = [], []
    for name, args, doc, build in specs:
        node = node_api.create_node(name, args, doc=doc)
        if check is not None:
            check(node, name)
        nodes.append(node)
        at_exits.append(build(node))
    try:
        node_api.spin(nodes)
    finally:
        for at_exit in reversed(at_exits):
            if at_exit is not None:
                at_exit()
    return 0


def fail(node, exc):
    """Leave with status 2 and one line naming the node (bad scenario, violated assumption)."""
    exit_on_parameter_error(node.fqn, exc)


def declare_scenario(node):
    """The ``scenario`` parameter: path of the ``kind: consensus`` file every node reads."""
    return node.declare('scenario', None, 'consensus scenario file (kind: consensus) that the '
                        'leader, every follower and every plant read, so that they share S, Q, '
                        'the graph, epsilon and mu', kind='str')


def declare_agent_id(node):
    """The ``agent_id`` parameter; 0 takes N from the namespace ``/uavN``."""
    agent_id = node.declare('agent_id', 0, 'follower id i in the scenario (1..N); 0: the N of '
                            'the namespace /uavN', lo=0, hi=100000)
    if agent_id == 0:
        match = _UAV_NS.match(node.namespace)
        if not match:
            fail(node, ZeppelinError(f"agent_id: not set and the namespace {node.namespace!r} is "
                                     "not /uavN; pass -p agent_id:=N"))
        agent_id = int(match.group(1))
    return agent_id


def load_scenario_file(node, path, kinds=None):
    """The scenario at ``path`` (:func:`zeppelin_swarm.scenario.load`, only ``kinds`` accepted);
    exits 2 with one line naming the file and key when it is bad."""
    try:
        return scenario.load(path, kinds)
    except ZeppelinError as exc:
        fail(node, exc)


def load_design(node, path, agent_id=None):
    """Parse and design the consensus scenario at ``path`` (the simulator's own parser and
    design, :func:`zeppelin_swarm.agent.design.design`).

    Returns the :class:`zeppelin_swarm.agent.design.Design`; exits 2 with one line when the
    file is bad, an assumption fails, or ``agent_id`` is not one of its followers.
    """
    sc = load_scenario_file(node, path, ('consensus',))
    try:
        des = design(sc)
    except ZeppelinError as exc:
        fail(node, exc)
    if agent_id is not None and not 1 <= agent_id <= sc.N:
        fail(node, ZeppelinError(f'agent_id: {agent_id} is not a follower of {path} '
                                 f'(ids 1..{sc.N})'))
    for text in des.warnings:
        node.logger.warn(text)
    return des


def load_agent_model(node, path, agent_id):
    """Agent ``agent_id`` of the consensus or mission scenario at ``path`` as a vehicle
    (:class:`zeppelin_swarm.agent.design.AgentModel`); exits 2 with one line when the file is
    bad, an assumption fails or the agent is not in it."""
    sc = load_scenario_file(node, path)
    try:
        model = agent_model(sc, agent_id)
    except ZeppelinError as exc:
        fail(node, exc)
    except ValueError as exc:
        fail(node, ZeppelinError(f'agent_id: {exc}'))
    for text in model.warnings:
        node.logger.warn(text)
    return model


def rejected_summary(node):
    """``rejected messages: N (topic: reason: n; ...)`` for the exit report."""
    items = sorted(node.rejected.items())
    if not items:
        return 'rejected messages: 0'
    return (f'rejected messages: {sum(n for _, n in items)} ('
            + '; '.join(f'{t}: {r}: {n}' for (t, r), n in items) + ')')


class Latest:
    """The newest valid sample of one topic, as parsed by a :mod:`~zeppelin_swarm.ros.convert`
    reader returning a tuple whose first item is the stamp (s).

    A malformed sample is handed to ``node.reject`` (counted, first one logged) and the previous
    sample stays; a sample stamped older than the one held is ignored. ``received`` is the
    monotonic time [s] the held sample (or one of the same stamp) last arrived (a clock read
    that costs nothing beside the ROS clock's, on a 400 Hz topic). ``wake=False`` for a
    topic only a timer reads: its samples are taken just before the timer runs (see
    ``node.subscription``).
    """

    def __init__(self, node, topic, type_name, parse, qos='default', wake=True):
        self.node, self.parse = node, parse
        self.value, self.t, self.received = None, -math.inf, -math.inf
        self.sub = node.subscription(topic, type_name, self._receive, qos, wake=wake)
        self.topic = self.sub.topic

    def _receive(self, msg):
        try:
            value = self.parse(msg)
        except convert.BadMessage as exc:
            self.node.reject(self.topic, str(exc))
            return
        if value[0] >= self.t:
            self.value, self.t, self.received = value, value[0], time.monotonic()

    def age(self, now):
        """Seconds since the held sample's stamp (inf when none)."""
        return now - self.t

    def fresh(self, now, timeout):
        return self.value is not None and now - self.t <= timeout

    def heard(self, timeout):
        """Whether a sample arrived in the last ``timeout`` [s], whatever its stamp."""
        return self.value is not None and time.monotonic() - self.received <= timeout


class LoopClock:
    """Start and end times of the last ``capacity`` ticks of a periodic loop (monotonic clock),
    and the CPU time each tick took (the spinning thread's, ``time.thread_time``).

    Gives the period error (actual minus nominal period) and the work time of a tick for the
    exit report and, when ``dump_path`` is set, saves them as a (K, 3) ``.npy`` array of
    [start, end, cpu] (s) at exit (used by the ``control-loop`` benchmark). The CPU time leaves
    out waiting for the CPU (which the work time includes) and other threads' work.
    """

    def __init__(self, rate_hz, dump_path='', capacity=1 << 18):
        self.period = 1.0 / rate_hz
        self.dump_path = dump_path
        self._ticks = np.zeros((capacity, 3))
        self._n = 0
        self._cpu = 0.0

    def tick(self):
        """Call at the start of a tick."""
        self._ticks[self._n % len(self._ticks), 0] = time.monotonic()
        if self.dump_path:          # a system call (~2 us here): only when it is saved
            self._cpu = time.thread_time()

    def done(self):
        """Call at the end of a tick."""
        row = self._ticks[self._n % len(self._ticks)]
        if self.dump_path:
            row[2] = time.thread_time() - self._cpu
        row[1] = time.monotonic()
        self._n += 1

    def timed(self, step):
        """``step()`` as a timer callback that records each call as one tick."""
        def tick():
            self.tick()
            step()
            self.done()
        return tick

    def records(self):
        """(K, 3) [start, end, cpu] of the completed ticks, oldest first."""
        n, size = self._n, len(self._ticks)
        if n <= size:
            return self._ticks[:n].copy()
        k = n % size
        return np.concatenate([self._ticks[k:], self._ticks[:k]])

    def times(self):
        return self.records()[:, 0]

    def summary(self):
        """One line: ticks and |period error| median / p99 / max in microseconds."""
        rec = self.records()
        err = np.abs(np.diff(rec[:, 0]) - self.period) * 1e6
        if err.size == 0:
            return f'{self._n} ticks'
        work = (rec[:, 1] - rec[:, 0]) * 1e6
        return (f'{self._n} ticks at {1 / self.period:g} Hz, |period error| median '
                f'{np.median(err):.0f} us, p99 {np.percentile(err, 99):.0f} us, '
                f'max {err.max():.0f} us; tick work median {np.median(work):.0f} us, '
                f'p99 {np.percentile(work, 99):.0f} us')

    def save(self):
        if self.dump_path:
            np.save(self.dump_path, self.records())


class FollowerOutput:
    """What both follower modes (consensus, mission) do at the end of a tick and at exit.

    Needs ``node``, ``params`` (``agent_id``, ``frame_id``), ``cmd_pub``, ``cmd_cls``, ``clock``
    (a :class:`LoopClock`) and ``holds`` (holds entered so far).
    """

    def publish_command(self, t, u, mode):
        """``InputCommand`` u (q,) in ``mode`` (``MODE_TRACK`` / ``MODE_HOLD``) stamped ``t``."""
        self.cmd_pub.publish(convert.command_msg(
            self.cmd_cls, convert.header(self.node, t, self.params.frame_id),
            self.params.agent_id, u, mode))

    def report(self):
        """The exit diagnostics line (loop timing, holds, rejected messages)."""
        self.clock.save()
        self.node.logger.info(f'loop: {self.clock.summary()}; holds entered: {self.holds}; '
                              + rejected_summary(self.node))
