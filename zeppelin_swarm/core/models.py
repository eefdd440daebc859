"""UAV models of Section 4.1: virtual leader (18), follower (19), formation shift (20).

State order (as in ``msg_defs/msg/AgentState.msg``): blocks per derivative, axes inside, e.g.
for D = 3 the follower state is ``[p_x, p_y, p_z, v_x, v_y, v_z]`` and the leader state
``w = [p (D), v (D), a (D), j (D)]``. Units m, m/s, m/s^2, m/s^3; frame ENU.
"""
import numpy as np

__all__ = ['uav_leader', 'uav_follower', 'uav_leader_state', 'uav_blocks', 'formation_shift']


def _chain(blocks, D):
    """Block shift matrix: derivative k+1 feeds derivative k, (blocks D, blocks D)."""
    return np.kron(np.eye(blocks, k=1), np.eye(D))


def _check_axes(D):
    if D not in (1, 2, 3):
        raise ValueError(f'D: expected 1, 2 or 3 axes, got {D!r}')


def uav_leader(D):
    """Virtual leader (18) in ``D`` axes.

    Returns
    -------
    S : (4D, 4D) array
        ``dw/dt = S w`` with ``w = [p, v, a, j]``: p' = v, v' = a, a' = j, j' = 0.
    Q : (D, 4D) array
        ``y_0 = -Q w = p`` (so ``Q = -[I 0 0 0]``).
    """
    _check_axes(D)
    return _chain(4, D), -np.hstack([np.eye(D), np.zeros((D, 3 * D))])


def uav_follower(D):
    """Follower (19) in ``D`` axes: x = [p, v], actuator s = a, input u = jerk.

    Returns
    -------
    A : (2D, 2D), B : (2D, D), C : (D, 2D), W : (2D, 4D) arrays
        ``dx/dt = A x + B sigma_p(s)``, ``y = C x = p``; no disturbance (``W = 0``).
    """
    _check_axes(D)
    A = _chain(2, D)
    B = np.vstack([np.zeros((D, D)), np.eye(D)])
    C = np.hstack([np.eye(D), np.zeros((D, D))])
    return A, B, C, np.zeros((2 * D, 4 * D))


def uav_leader_state(p, v=None, a=None, j=None):
    """``w`` of (18) from position, velocity, acceleration and jerk (each (D,), default 0)."""
    p = np.atleast_1d(np.asarray(p, float))
    parts = [p] + [np.zeros_like(p) if z is None else np.atleast_1d(np.asarray(z, float))
                   for z in (v, a, j)]
    return np.concatenate(parts)


def uav_blocks(w, D):
    """Split a leader state ``w`` (4D,) or follower state (2D,) into its (D,) blocks."""
    w = np.asarray(w, float)
    return tuple(w[k * D:(k + 1) * D] for k in range(w.shape[-1] // D))


def formation_shift(x, offset):
    """Shifted follower state of (20): ``x_hat = [p - Delta p, v]``.

    Law (6) on ``x_hat`` makes ``p_i - Delta p_i -> p_0``, i.e. the follower holds its slot
    ``Delta p_i`` (m, ENU) relative to the virtual leader.

    Parameters
    ----------
    x : (2D,) or (..., 2D) array
        Follower state [p, v].
    offset : (D,) array
        Delta p_i^f of (20).
    """
    x = np.array(x, dtype=float)
    offset = np.asarray(offset, float)
    x[..., :offset.shape[-1]] -= offset
    return x
