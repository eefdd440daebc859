"""The actuator model of (2) run by the bridge for a real vehicle (UAV case (19)).

A real vehicle takes position/velocity/acceleration setpoints, not jerk. The bridge therefore
plays the part of (19)'s actuator and double integrator itself: the jerk command ``u`` of law (6)
is rate-limited, ``s' = sigma_r(u)`` (acceleration state), position-limited, ``a = sigma_p(s)``,
and integrated into the velocity and position references ``v' = a``, ``p' = v``. The vehicle's
own controller then tracks ``(p, v, a)``. This is exactly the core's
:class:`~zeppelin_swarm.core.steppers.Plant` on the matrices of
:func:`~zeppelin_swarm.core.models.uav_follower`; nothing is re-derived here.
"""
import numpy as np

from ..core.models import uav_follower, uav_leader
from ..core.steppers import Plant, sigma_r

__all__ = ['SetpointGenerator', 'brake_command']


class SetpointGenerator:
    """Reference ``(p, v, a)`` from jerk commands through the saturated actuator of (19).

    Parameters
    ----------
    D : int
        Axes (2 or 3).
    dt : float
        Step [s] (the setpoint period).
    p, r : float
        Position limit (acceleration, m/s^2) and rate limit (jerk, m/s^3) of (2).

    Attributes
    ----------
    x : ndarray (2D,)
        Reference state ``[p (D), v (D)]`` [m, m/s], ENU.
    s : ndarray (D,)
        Actuator state (acceleration before sigma_p) [m/s^2]: the bridge's own actuator state,
        reported on the agent's ``state`` topic.
    """

    def __init__(self, D, dt, p, r):
        A, B, _, W = uav_follower(D)
        S, _ = uav_leader(D)
        self.D, self.dt = D, float(dt)
        self.plant = Plant(A, B, W, S, dt, p, r)
        self.x = np.zeros(2 * D)
        self.s = np.zeros(D)

    def reset(self, position, velocity, s=None):
        """Re-anchor the references on the measured vehicle state (start, link recovery)."""
        self.x = np.concatenate([np.asarray(position, float)[:self.D],
                                 np.asarray(velocity, float)[:self.D]])
        if s is not None:
            self.s = np.asarray(s, float).reshape(self.D).copy()

    def step(self, u):
        """Advance one ``dt`` under jerk ``u`` (D,); returns the setpoint ``(p, v, a)``, each (D,)."""
        self.x, self.s = self.plant.step(self.x, self.s, np.asarray(u, float).reshape(self.D))
        return self.setpoint()

    def setpoint(self):
        """Current ``(p, v, sigma_p(s))``, each (D,)."""
        D = self.D
        return self.x[:D].copy(), self.x[D:].copy(), self.plant.actuator.output(self.s)


def brake_command(v, s, r, rate=1.0):
    """Jerk that brings the reference to rest when no command arrives (the bridge's own hold).

    ``u = sigma_r(-2 w s - w^2 v)`` makes the reference chain ``v' = a, a' = u`` critically
    damped with rate ``w`` [1/s] while unsaturated, so ``v, a -> 0``; the position settles
    wherever that leaves it.

    Parameters
    ----------
    v, s : ndarray (D,)
        Reference velocity [m/s] and actuator state [m/s^2].
    r : float
        Rate limit [m/s^3].
    rate : float
        w [1/s].
    """
    return sigma_r(-2.0 * rate * np.asarray(s, float) - rate ** 2 * np.asarray(v, float), r)
