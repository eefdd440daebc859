"""Operations of one vehicle: take-off, land, emergency stop, as a state machine (pure Python).

The vehicle side of an agent (the simulated ``plant``, the ``bridge`` to a real vehicle) owns
one :class:`VehicleOps`; the ``ops`` node and ``zeppelin-swarm ops`` reach it through the
agent's services (``docs/operations.md``). States and what is allowed from each::

    IDLE / LANDED --takeoff--> TAKING_OFF --(climb done)--> FLYING --land--> LANDING
    TAKING_OFF --land--> LANDING --(descent done, disarm)--> LANDED
    any --emergency_stop--> STOPPED  (final: restart the vehicle's process)

A climb or a descent is one jerk-limited time-optimal primitive on the vertical axis (ruckig,
``minimum_duration`` = the requested duration), from the vehicle's current vertical state to
rest at the target height, inside the vehicle limits ``v_max``, ``a_max``, ``j_max``. While
TAKING_OFF the horizontal axes are held at rest; from FLYING on (and while LANDING) the follower's
commands drive them ("hand over to the follower"). A request that is not allowed is refused with
the reason, the state unchanged; the emergency stop is always accepted and wins over every state.
"""
import math
from dataclasses import dataclass
from enum import IntEnum

from ruckig import InputParameter, Result, Ruckig, Trajectory

__all__ = ['OpsState', 'VerticalLimits', 'VehicleOps', 'agent_mask']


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
#: states in which the follower's commands move the vehicle horizontally
HORIZONTAL = frozenset({OpsState.FLYING, OpsState.LANDING})


def _said(state):
    return state.name.lower().replace('_', ' ')


@dataclass(frozen=True)
class VerticalLimits:
    """Vertical limits of the vehicle [m/s, m/s^2, m/s^3] and the highest allowed height [m]."""
    v_max: float
    a_max: float
    j_max: float
    max_height: float = 10.0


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

    Every request method takes the time ``t`` [s, any monotonic clock shared with
    :meth:`step`] and returns ``(accepted: bool, message: str)``.
    """

    def __init__(self, limits, ground=0.0, z0=None):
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

    @property
    def armed(self):
        return self.state in ARMED

    @property
    def horizontal(self):
        """True when the follower's commands should move the vehicle."""
        return self.state in HORIZONTAL

    @property
    def height(self):
        """Height above the ground [m]."""
        return self.z - self.ground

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

    def takeoff(self, t, height, duration=0.0):
        """Climb to ``height`` above the ground; allowed from IDLE and LANDED."""
        if self.state not in (OpsState.IDLE, OpsState.LANDED):
            return False, f'take-off refused: the vehicle is {_said(self.state)}'
        if not (math.isfinite(height) and 0 < height <= self.limits.max_height):
            return False, (f'take-off refused: height must be in (0, {self.limits.max_height:g}]'
                           f' m, got {height:g}')
        why = self._checked(duration) or self._primitive(t, self.ground + height, duration)
        if why:
            return False, f'take-off refused: {why}'
        self._enter(OpsState.TAKING_OFF, f'taking off to {height:g} m in '
                                         f'{self._traj.duration:.2f} s')
        return True, self.message

    def land(self, t, duration=0.0):
        """Descend to the ground and disarm; allowed from TAKING_OFF and FLYING."""
        if self.state not in (OpsState.TAKING_OFF, OpsState.FLYING):
            return False, f'landing refused: the vehicle is {_said(self.state)}'
        why = self._checked(duration) or self._primitive(t, self.ground, duration)
        if why:
            return False, f'landing refused: {why}'
        self._enter(OpsState.LANDING, f'landing in {self._traj.duration:.2f} s')
        return True, self.message

    def emergency_stop(self, t, why='emergency stop requested'):
        """Cut the vehicle at once (always accepted; final)."""
        self.step(t)
        if self.state == OpsState.STOPPED:
            return True, 'already stopped'
        self._traj = None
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
