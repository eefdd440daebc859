"""Operations of one vehicle: take-off, land, emergency stop, as a state machine (pure Python).

The vehicle side of an agent (the simulated ``plant``, the ``bridge`` to a real vehicle) owns
one :class:`VehicleOps`; the ``ops`` node and ``zeppelin-swarm ops`` reach it through the
agent's services (``docs/operations.md``). States and what is allowed from each::

    IDLE / LANDED --takeoff--> TAKING_OFF --(climb done)--> FLYING --land--> LANDING
    TAKING_OFF --land--> LANDING --(descent done, disarm)--> LANDED
    any --emergency_stop--> STOPPED  (final: restart the vehicle's process)

A climb or a descent is one jerk-limited time-optimal primitive on the vertical axis (ruckig,
``minimum_duration`` = the requested duration), from the vehicle's current vertical state to
rest at the target height, inside the vehicle limits ``v_max``, ``a_max``, ``j_max``.

Only in FLYING do the follower's commands drive the vehicle ("hand over to the follower"). In
every other state but STOPPED the vehicle flies :meth:`VehicleOps.model_reference`, given the
model's axes (``axes`` > 0) and the vehicle's state on its model axes at each request: on the
ground and while climbing the horizontal axes rest at the take-off point; a landing holds them
at the point where it began -- one jerk-limited primitive per landing (ruckig, inside
``hold_limits`` on every axis) from the vehicle's position, velocity and acceleration at the
request to rest at that point, so the reference is continuous in p, v and a at the hand-back
and the vehicle descends in place (as Crazyswarm2's and PX4's land do); the descent lasts at
least as long as that primitive, so the vehicle touches down at rest. When the vertical is one
of the model's axes (``vertical_axis``, a 3-D mission) that axis of the reference is the climb
or descent, which starts from the vehicle's own vertical state. A request that is not allowed
is refused with the reason, the state unchanged; the emergency stop is always accepted and wins
over every state.
"""
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from ..planning.primitives import PrimitiveGenerator
from .tracking import planner_bounds

__all__ = ['OpsState', 'VerticalLimits', 'HoldLimits', 'VehicleOps', 'CommandLossBrake',
           'agent_mask']


class OpsState(IntEnum):
    """Equal to the constants of ``zeppelin_swarm_msgs/msg/OpsState``."""
    IDLE = 0
    TAKING_OFF = 1
    FLYING = 2
    LANDING = 3
    LANDED = 4
    STOPPED = 5


#: states in which the vehicle is armed (motors running)
ARMED = frozenset({OpsState.TAKING_OFF, OpsState.FLYING, OpsState.LANDING})
#: states in which the follower's commands move the vehicle
FOLLOWER = frozenset({OpsState.FLYING})


def _said(state):
    return state.name.lower().replace('_', ' ')


@dataclass(frozen=True)
class VerticalLimits:
    """Vertical limits of the vehicle [m/s, m/s^2, m/s^3] and the highest allowed height [m]."""
    v_max: float
    a_max: float
    j_max: float
    max_height: float = 10.0


@dataclass(frozen=True)
class HoldLimits:
    """Per-axis limits of the model's axes while the vehicle is held (a landing's horizontal
    primitive) [m/s, m/s^2, m/s^3]: the vehicle's v_max, a_max (p of (2)) and j_max (r)."""
    v_max: float
    a_max: float
    j_max: float


class VehicleOps:
    """The operational state machine of one vehicle and its vertical reference.

    Parameters
    ----------
    limits : VerticalLimits
        Vertical limits; every primitive stays inside them.
    ground : float
        ENU z of the ground under the vehicle [m] (the take-off and landing height).
    z0 : float, optional
        Initial height [m] (default ``ground``: idle on the ground).

    axes : int, optional
        D, the model's axes (0: unknown; :meth:`model_reference` is then None).
    hold_limits : HoldLimits, optional
        Limits of a landing's horizontal primitive (required with ``axes`` > 0).
    vertical_axis : int, optional
        Index of the vertical among the model's axes (a 3-D model), None when the vertical is
        beyond the model (a planar swarm at an altitude).

    Every request method takes the time ``t`` [s, any monotonic clock shared with
    :meth:`step`] and returns ``(accepted: bool, message: str)``; ``pva`` (3, axes) is the
    vehicle's position [m], velocity [m/s] and acceleration [m/s^2] on its model axes at ``t``
    (ENU).
    """

    def __init__(self, limits, ground=0.0, z0=None, axes=0, hold_limits=None,
                 vertical_axis=None):
        self.limits, self.ground = limits, float(ground)
        self.state = OpsState.IDLE
        self.message = 'idle on the ground'
        self.z = self.ground if z0 is None else float(z0)
        self.vz = self.az = 0.0
        self._traj, self._t0 = None, 0.0
        self._otg = Ruckig(1)
        self._inp = InputParameter(1)
        self._inp.max_velocity = [limits.v_max]
        self._inp.max_acceleration = [limits.a_max]
        self._inp.max_jerk = [limits.j_max]
        self.axes, self.vertical_axis = int(axes), vertical_axis
        if self.axes and hold_limits is None:
            raise ValueError('VehicleOps: hold_limits are required with axes > 0')
        if vertical_axis is not None and not 0 <= vertical_axis < self.axes:
            raise ValueError(f'VehicleOps: vertical_axis {vertical_axis} is not one of the '
                             f'{self.axes} model axes')
        self._flat = [k for k in range(self.axes) if k != vertical_axis]
        self.hold_limits = hold_limits
        self.anchor = None             # (axes,) the point the vehicle is held at [m]
        self._hold, self._hold_t0 = None, 0.0
        n = len(self._flat)
        if n:
            self._hold_otg, self._hold_inp = Ruckig(n), InputParameter(n)
            self._hold_inp.max_velocity = [hold_limits.v_max] * n
            self._hold_inp.max_acceleration = [hold_limits.a_max] * n
            self._hold_inp.max_jerk = [hold_limits.j_max] * n

    @property
    def armed(self):
        return self.state in ARMED

    @property
    def follower_drives(self):
        """True when the follower's commands should move the vehicle (FLYING)."""
        return self.state in FOLLOWER

    @property
    def height(self):
        """Height above the ground [m]."""
        return self.z - self.ground

    def set_ground(self, ground):
        """Move the ground to ENU z ``ground`` [m] (learnt at the first telemetry), keeping the
        height."""
        self.z += float(ground) - self.ground
        self.ground = float(ground)

    def _pva(self, pva):
        """``pva`` as a (3, axes) array, or None when it is not finite (no state yet)."""
        pva = np.array(pva, float).reshape(3, self.axes)
        return pva if np.all(np.isfinite(pva)) else None

    def _hold_from(self, t, pva):
        """The landing's horizontal primitive from ``pva`` to rest where it is now; None when
        there are no horizontal model axes, else why not (or '' when done)."""
        self.anchor = pva[0].copy()
        self._hold = None
        if not self._flat:
            return ''
        lim, inp, f = self.hold_limits, self._hold_inp, self._flat
        inp.current_position = list(pva[0, f])
        inp.current_velocity = list(np.clip(pva[1, f], -lim.v_max, lim.v_max))
        inp.current_acceleration = list(np.clip(pva[2, f], -lim.a_max, lim.a_max))
        inp.target_position = list(pva[0, f])
        inp.target_velocity = inp.target_acceleration = [0.0] * len(f)
        traj = Trajectory(len(f))
        result = self._hold_otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            return f'no horizontal hold primitive within the limits ({result})'
        self._hold, self._hold_t0 = traj, t
        return ''

    def model_reference(self, t):
        """What the vehicle flies on its model axes at ``t`` when the follower does not drive
        it: ``(3, axes)`` p [m], v [m/s], a [m/s^2] (ENU), or None (FLYING, STOPPED, or no
        model axes / no state given yet).

        On the ground and climbing: at rest at the take-off point; landing: the hold primitive
        (rest at its end). The vertical model axis, if any, is the climb or descent."""
        self.step(t)
        if self.state in FOLLOWER or self.state == OpsState.STOPPED or self.anchor is None:
            return None
        ref = np.zeros((3, self.axes))
        ref[0] = self.anchor
        if self._hold is not None and self.state == OpsState.LANDING:
            tau = min(max(t - self._hold_t0, 0.0), self._hold.duration)
            ref[:, self._flat] = np.array(self._hold.at_time(tau), float)
        if self.vertical_axis is not None:
            ref[:, self.vertical_axis] = self.z, self.vz, self.az
        return ref

    def _primitive(self, t, target, duration):
        self.step(t)
        inp = self._inp
        inp.current_position, inp.current_velocity = [self.z], [self.vz]
        inp.current_acceleration = [self.az]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [target], [0.0], [0.0]
        inp.minimum_duration = float(duration) if duration > 0 else None
        traj = Trajectory(1)
        result = self._otg.calculate(inp, traj)
        if result not in (Result.Working, Result.Finished):
            return f'no primitive to {target:g} m within the limits ({result})'
        self._traj, self._t0 = traj, t
        return None

    def _checked(self, duration):
        if not (math.isfinite(duration) and duration >= 0):
            return f'duration must be a finite number >= 0 s, got {duration:g}'
        return None

    def takeoff(self, t, height, duration=0.0, pva=None):
        """Climb to ``height`` above the ground; allowed from IDLE and LANDED. With ``pva``,
        the horizontal model axes rest at its position while climbing."""
        if self.state not in (OpsState.IDLE, OpsState.LANDED):
            return False, f'take-off refused: the vehicle is {_said(self.state)}'
        if not (math.isfinite(height) and 0 < height <= self.limits.max_height):
            return False, (f'take-off refused: height must be in (0, {self.limits.max_height:g}]'
                           f' m, got {height:g}')
        if pva is not None and self.axes:
            pva = self._pva(pva)
            if pva is None:
                return False, 'take-off refused: the vehicle\'s state is not known yet'
        why = self._checked(duration) or self._primitive(t, self.ground + height, duration)
        if why:
            return False, f'take-off refused: {why}'
        if pva is not None and self.axes:
            self.anchor, self._hold = pva[0].copy(), None
        self._enter(OpsState.TAKING_OFF, f'taking off to {height:g} m in '
                                         f'{self._traj.duration:.2f} s')
        return True, self.message

    def land(self, t, duration=0.0, pva=None):
        """Descend to the ground and disarm; allowed from TAKING_OFF and FLYING. With ``pva``
        the horizontal model axes are held where the vehicle is (module docstring)."""
        self.step(t)
        if self.state not in (OpsState.TAKING_OFF, OpsState.FLYING):
            return False, f'landing refused: the vehicle is {_said(self.state)}'
        why = self._checked(duration)
        if not why and pva is not None and self.axes:
            pva = self._pva(pva)
            if pva is None:
                return False, 'landing refused: the vehicle\'s state is not known'
            if self.vertical_axis is not None and self.state == OpsState.FLYING:
                # the follower flew the vertical: the descent starts from its state
                self.z, self.vz, self.az = (float(x) for x in pva[:, self.vertical_axis])
                self.az = min(max(self.az, -self.limits.a_max), self.limits.a_max)
                self.vz = min(max(self.vz, -self.limits.v_max), self.limits.v_max)
            why = self._hold_from(t, pva)
            if self._hold is not None:
                duration = max(duration, self._hold.duration)
        why = why or self._primitive(t, self.ground, duration)
        if why:
            self._hold = None
            return False, f'landing refused: {why}'
        self._enter(OpsState.LANDING, f'landing in {self._traj.duration:.2f} s')
        return True, self.message

    def emergency_stop(self, t, why='emergency stop requested'):
        """Cut the vehicle at once (always accepted; final)."""
        self.step(t)
        if self.state == OpsState.STOPPED:
            return True, 'already stopped'
        self._traj = self._hold = None
        self.vz = self.az = 0.0
        self._enter(OpsState.STOPPED, f'{why} (setpoints cut in state '
                                      f'{_said(self.state)})')
        return True, self.message

    def _enter(self, state, message):
        self.state, self.message = state, message

    def step(self, t):
        """Advance the vertical reference to ``t``; returns ``(z, vz, az)`` [m, m/s, m/s^2].

        Ends a finished climb in FLYING and a finished descent in LANDED (disarmed)."""
        if self._traj is not None:
            tau = t - self._t0
            if tau >= self._traj.duration:
                self.z, self.vz, self.az = self._traj.at_time(self._traj.duration)[0][0], 0.0, 0.0
                self._traj = None
                if self.state == OpsState.TAKING_OFF:
                    self._enter(OpsState.FLYING, f'flying at {self.height:.2f} m')
                elif self.state == OpsState.LANDING:
                    self.z = self.ground
                    self._enter(OpsState.LANDED, 'landed and disarmed')
            else:
                p, v, a = self._traj.at_time(max(tau, 0.0))
                self.z, self.vz, self.az = p[0], v[0], a[0]
        return self.z, self.vz, self.az


def agent_mask(ids):
    """The ``agent_mask`` of ``ids`` (bit i-1 for agent i; ids 1..32)."""
    mask = 0
    for i in ids:
        if not 1 <= i <= 32:
            raise ValueError(f'agent id {i}: a mask holds agents 1..32')
        mask |= 1 << (i - 1)
    return mask


class CommandLossBrake:
    """The failsafe of a flying UAV (19) whose follower's commands stopped (the follower
    died): its autopilot brings it to rest by itself -- as PX4 holds when the offboard
    setpoints stop -- here time-optimally and jerk-limited, per axis, from its p, v, a at the
    loss, at ``limits``: the swarm's leader limits, at which its peers' slots brake when their
    planners stop the swarm for it, so that the stops keep the formation's spacing.

    Parameters
    ----------
    limits : (float, float, float)
        v [m/s], a [m/s^2], j [m/s^3] of the stop.
    dimension : int
        D, the model's axes.
    hold : float
        [s] the newest command is flown this long, then the brake begins (a jerk command flown
        on for a whole timeout took a vehicle beyond the leader's limits and 1.3 m aside).
    """

    def __init__(self, limits, dimension, hold=0.05):
        self._gen = PrimitiveGenerator(int(dimension), *map(float, limits))
        self.hold = float(hold)
        self.since, self._traj = None, None

    @classmethod
    def of_mission(cls, sc, dimension, hold=0.05):
        """The failsafe of a vehicle of mission ``sc`` (``dimension`` axes): at the limits
        every stop of the swarm brakes at, the leader's as :func:`~zeppelin_swarm.agent.
        tracking.planner_bounds` derates them (the planners' stops, the followers' brake and
        the failsafe leader, which predicts this brake, use these; the file's
        ``planner.leader_limits`` are higher on a derated map)."""
        return cls(planner_bounds(sc).leader_limits, dimension, hold)

    def flies(self, age, timeout):
        """Whether a command ``age`` s old is still flown: within ``hold`` (and ``timeout``, after
        which the vehicle side reports its state stale); else the brake flies the vehicle."""
        return age <= min(self.hold, timeout)

    @property
    def active(self):
        return self._traj is not None

    def begin(self, t, pva):
        """The commands stopped; the brake starts at time ``t`` [s] from ``pva`` (3, D)."""
        self.since, self._traj = float(t), self._gen.brake(np.asarray(pva, float))

    def end(self):
        """Commands again: the follower drives the vehicle."""
        self.since, self._traj = None, None

    def state(self, t):
        """p, v, a (each (D,)) of the brake at time ``t`` [s] (at rest once it is over)."""
        p, v, a, _ = self._traj.sample([t - self.since])
        if t - self.since >= self._traj.duration:
            return p[0], np.zeros_like(v[0]), np.zeros_like(a[0])
        return p[0], v[0], a[0]
