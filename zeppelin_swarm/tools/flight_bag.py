"""``zeppelin-swarm mission FILE --record F.mcap``: the in-process flight written as the
recording of a multi-process flight, so ``zeppelin-swarm plot``, Foxglove and ``ros2 bag``
open it like one.

:class:`FlightBag` is the simulator's recorder (``MissionSim(..., recorder=...)``); it writes
through :class:`~zeppelin_swarm.ros.bag.BagWriter` what the nodes would publish, with their
topic names, types, QoS offers and contents, per agent under ``/uav<id>``:

- ``state`` (AgentState): the plant's state after every control tick, stamped with its time;
- ``command`` (InputCommand): the follower's command of each tick (``MODE_HOLD`` once it
  brakes a stale reference, as the follower node does);
- ``pose`` (PoseStamped) at the planner node's default ``pose_hz``;
- ``hyperplanes``, ``leader_proposal``, ``formation_vote``: every round's payload, and
  ``reference``, ``plan``, ``plan_path``, ``leader_path``, ``markers`` of every decided cycle
  (built by :mod:`zeppelin_swarm.nodes.planner_messages`, as the planner node builds them);
- ``/mission_starts``: every agent's start at the epoch; the scenario as the attachment
  ``scenario.yaml``.

Not written: ``ops_state`` (the simulator flies no take-off or landing) and the log topics.

Times: ROS time = ``epoch`` + mission time (the epoch: the wall clock when the flight starts,
unless given). A cycle opens at t0 and mission time stands still while the simulator computes
it, so round-0 payloads are stamped t0 (``read_recording`` recovers the epoch from them, as from a
real flight), later rounds and the results t0 plus the sender's compute time so far (so the
replay's ``planner_cycle_ms`` is the simulator's).
"""
import time
from pathlib import Path

from ..nodes.planner_messages import POSE_HZ, payload_message, pose_message, result_messages
from ..planning.protocol import StartData
from ..ros import convert
from ..ros.bag import BagWriter, Offer
from ..ros.base import time_parts
from ..ros.cdr import sample_bytes
from ..ros.idl import struct_class
from ..ros.qos import profile
from ..ros.topics import QOS, SCENARIO_ATTACHMENT, TYPES

__all__ = ['FlightBag']


class FlightBag:
    """Record a :class:`~zeppelin_swarm.sim.mission.MissionSim` flight as ``path`` (MCAP).

    Parameters
    ----------
    path : str or os.PathLike
    scenario : MissionScenario
    scenario_file : str or os.PathLike
        The mission file (attached; its stem names the mission in ``/mission_starts``).
    epoch : float, optional
        ROS time [s] of mission time 0; default now.
    frame_id : str
        Frame of every header (the nodes' default ``world``).

    Raises
    ------
    ParameterError
        The file cannot be created.
    """

    def __init__(self, path, scenario, scenario_file, epoch=None, frame_id='world',
                 namespace='/uav{id}'):
        self.sc, self.frame_id, self.namespace = scenario, frame_id, namespace
        self.epoch = time.time() if epoch is None else float(epoch)
        self.bag = BagWriter(path, 'mission')
        self._last_pose = {}
        file = Path(scenario_file)
        self.bag.attach(SCENARIO_ATTACHMENT, file.read_bytes(), self._ns(0.0))
        for i in scenario.ids:
            self._put('/mission_starts', 'mission_starts', 0.0, convert.start_msg(
                struct_class, self._header(0.0), StartData(i, file.stem, self.epoch)))

    # -- what the simulator calls --------------------------------------------------------------
    def payload(self, t0, agent, k, payload, spent):
        """``agent``'s round-``k`` payload of the cycle opened at ``t0`` [s], sent after
        ``spent`` s of compute in the cycle (round 0: stamped t0, the cycle's opening)."""
        t = t0 if k == 0 else t0 + spent
        topic, msg = payload_message(struct_class, self._header(t), agent.machine.phase(k),
                                     payload)
        self._put(self._agent_topic(agent.id, topic), topic, t, msg)

    def decided(self, t0, agent, cycle_s):
        """``agent`` decided the cycle opened at ``t0`` after ``cycle_s`` s of compute."""
        t = t0 + cycle_s
        for topic, msg in result_messages(struct_class, lambda: self._header(t), agent.machine,
                                          self.sc, self.epoch, t0):
            self._put(self._agent_topic(agent.id, topic), topic, t, msg)

    def control(self, t, agent):
        """``agent``'s control tick at ``t`` [s]: its command, then the plant's state at
        ``t + dt`` (and the pose when one is due)."""
        i, dt = agent.id, 1.0 / self.sc.control_rate
        cmd = struct_class(TYPES['command'])
        mode = cmd.MODE_HOLD if agent.braking else cmd.MODE_TRACK
        self._put(self._agent_topic(i, 'command'), 'command', t, convert.command_msg(
            cmd, self._header(t), i, agent.u, mode))
        t1 = t + dt
        C = agent.tracker.design.C
        self._put(self._agent_topic(i, 'state'), 'state', t1, convert.agent_state_msg(
            struct_class(TYPES['state']), self._header(t1), i, agent.x, agent.s, C @ agent.x))
        if t1 - self._last_pose.get(i, -1e9) >= 1.0 / POSE_HZ - 1e-9:
            self._last_pose[i] = t1
            topic, msg = pose_message(struct_class, self._header(t1), agent.x, self.sc.dimension)
            self._put(self._agent_topic(i, topic), topic, t1, msg)

    def close(self):
        """Write the bag metadata and close the file; returns ``{topic: messages}``."""
        self.bag.finish()
        return self.bag.counts()

    # -- writing -----------------------------------------------------------------------------
    def _ns(self, t):
        sec, nanosec = time_parts(self.epoch + t)
        return sec * 10**9 + nanosec

    def _header(self, t):
        return convert.header_msg(struct_class, self.epoch + t, self.frame_id)

    def _agent_topic(self, agent_id, topic):
        return f'{self.namespace.format(id=agent_id)}/{topic}'

    def _put(self, name, kind, t, msg):
        if name not in self.bag.channels:
            self.bag.channel(name, TYPES[kind],
                             [Offer.of_profile(profile(QOS.get(kind, 'default')))])
        self.bag.write(name, sample_bytes(msg), self._ns(t))
