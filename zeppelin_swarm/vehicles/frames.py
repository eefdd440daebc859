"""Exact conversions between ROS frames (REP 103) and MAVLink/aerospace frames.

ROS uses a world frame ENU (x east, y north, z up) and a body frame FLU (x forward, y left,
z up). MAVLink ``*_LOCAL_NED`` messages use NED (x north, y east, z down) and the body frame
FRD (x forward, y right, z down). Both pairs are related by fixed proper rotations:

* world: ``v_ned = R_NED_ENU @ v_enu`` with ``R_NED_ENU = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]``
  (swap x and y, negate z) — an involution, so the same map goes back;
* body: ``v_frd = R_FRD_FLU @ v_flu`` with ``R_FRD_FLU = diag(1, -1, -1)``, also an involution.

An attitude ``R_ENU_FLU`` (body to world) is therefore ``R_NED_FRD = R_NED_ENU R_ENU_FLU R_FLU_FRD``.
Quaternions are Hamilton, scalar first ``(w, x, y, z)`` (the MAVLink ``ATTITUDE_QUATERNION`` /
``SET_ATTITUDE_TARGET`` order), rotating body vectors into the world frame. Euler angles are
intrinsic Z-Y-X (yaw, pitch, roll), ``R = Rz(yaw) Ry(pitch) Rx(roll)``, the MAVLink ``ATTITUDE``
convention.

Every function takes arrays whose last axis has length 3 (vectors) or 4 (quaternions), so
trajectories of shape (..., 3) convert in one call.
"""
import numpy as np

__all__ = [
    'R_NED_ENU', 'R_FRD_FLU', 'ned_from_enu', 'enu_from_ned', 'frd_from_flu', 'flu_from_frd',
    'quat_multiply', 'quat_to_matrix', 'matrix_to_quat', 'quat_from_euler', 'euler_from_quat',
    'quat_ned_frd_from_enu_flu', 'quat_enu_flu_from_ned_frd',
    'euler_ned_frd_from_enu_flu', 'euler_enu_flu_from_ned_frd', 'wrap_angle',
]

R_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_FRD_FLU = np.diag([1.0, -1.0, -1.0])

# The two fixed rotations as unit quaternions (w, x, y, z): pi about (x + y)/sqrt(2) and pi about x.
_Q_NED_ENU = np.array([0.0, np.sqrt(0.5), np.sqrt(0.5), 0.0])
_Q_FLU_FRD = np.array([0.0, 1.0, 0.0, 0.0])


def _vec3(v, name):
    v = np.asarray(v, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f'{name}: expected an array whose last axis has length 3, got shape {v.shape}')
    return v


def ned_from_enu(v_enu):
    """World vector (position [m], velocity [m/s], acceleration [m/s^2]) from ENU to NED.

    Parameters
    ----------
    v_enu : array_like, shape (..., 3)
        East, north, up components.

    Returns
    -------
    ndarray, shape (..., 3)
        North, east, down components.
    """
    v = _vec3(v_enu, 'v_enu')
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def enu_from_ned(v_ned):
    """World vector from NED to ENU (the inverse of :func:`ned_from_enu`, which is the same map)."""
    v = _vec3(v_ned, 'v_ned')
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def frd_from_flu(v_flu):
    """Body vector (e.g. angular rate [rad/s]) from FLU to FRD: (x, -y, -z)."""
    v = _vec3(v_flu, 'v_flu')
    return v * np.array([1.0, -1.0, -1.0])


def flu_from_frd(v_frd):
    """Body vector from FRD to FLU (the same map as :func:`frd_from_flu`)."""
    v = _vec3(v_frd, 'v_frd')
    return v * np.array([1.0, -1.0, -1.0])


def quat_multiply(q1, q2):
    """Hamilton product ``q1 * q2`` of quaternions (w, x, y, z), shape (..., 4)."""
    q1, q2 = np.asarray(q1, dtype=float), np.asarray(q2, dtype=float)
    w1, x1, y1, z1 = np.moveaxis(q1, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q2, -1, 0)
    return np.stack([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2], axis=-1)


def _unit(q):
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f'quaternion: expected last axis of length 4 (w, x, y, z), got shape {q.shape}')
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0) or not np.all(np.isfinite(n)):
        raise ValueError('quaternion: expected a finite, non-zero quaternion')
    return q / n


def quat_to_matrix(q):
    """Rotation matrix, shape (..., 3, 3), of the unit quaternion ``q`` (w, x, y, z)."""
    w, x, y, z = np.moveaxis(_unit(q), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat(R):
    """Unit quaternion (w, x, y, z) with ``w >= 0`` of a rotation matrix ``R`` (3, 3).

    Uses the largest-diagonal branch (Shepperd's method), exact to rounding for any rotation.
    """
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f'R: expected a 3x3 rotation matrix, got shape {R.shape}')
    t = np.trace(R)
    k = int(np.argmax([t, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q if q[0] >= 0 else -q


def quat_from_euler(roll, pitch, yaw):
    """Quaternion (w, x, y, z) of intrinsic Z-Y-X Euler angles [rad] (``Rz(yaw) Ry(pitch) Rx(roll)``)."""
    cr, sr = np.cos(0.5 * roll), np.sin(0.5 * roll)
    cp, sp = np.cos(0.5 * pitch), np.sin(0.5 * pitch)
    cy, sy = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    return np.stack([cr * cp * cy + sr * sp * sy,
                     sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy], axis=-1)


def euler_from_quat(q):
    """Intrinsic Z-Y-X Euler angles (roll, pitch, yaw) [rad] of a quaternion (w, x, y, z).

    Pitch is in [-pi/2, pi/2], roll and yaw in (-pi, pi].
    """
    w, x, y, z = np.moveaxis(_unit(q), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def _canonical(q):
    """``q`` with non-negative scalar part (q and -q are the same rotation)."""
    return np.where(q[..., :1] < 0, -q, q)


def quat_ned_frd_from_enu_flu(q_enu_flu):
    """Attitude FRD-to-NED of a body whose attitude FLU-to-ENU is ``q_enu_flu`` (w, x, y, z)."""
    q = quat_multiply(quat_multiply(_Q_NED_ENU, _unit(q_enu_flu)), _Q_FLU_FRD)
    return _canonical(q)


def quat_enu_flu_from_ned_frd(q_ned_frd):
    """Attitude FLU-to-ENU of a body whose attitude FRD-to-NED is ``q_ned_frd`` (w, x, y, z)."""
    # Both fixed rotations are their own inverses (angle pi), up to the sign of the quaternion.
    q = quat_multiply(quat_multiply(_Q_NED_ENU, _unit(q_ned_frd)), _Q_FLU_FRD)
    return _canonical(q)


def wrap_angle(a):
    """Angle wrapped to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def euler_ned_frd_from_enu_flu(roll, pitch, yaw):
    """MAVLink ``ATTITUDE`` angles (FRD in NED) of ROS angles (FLU in ENU) [rad].

    ``roll`` is unchanged, ``pitch`` changes sign (positive is nose-down in FLU, nose-up in FRD)
    and ``yaw_ned = pi/2 - yaw_enu`` (ENU yaw is from east counter-clockwise, NED yaw from north
    clockwise). Exact away from the pitch singularity, like any Z-Y-X triple.
    """
    return (wrap_angle(roll), np.asarray(-pitch, dtype=float), wrap_angle(np.pi / 2 - yaw))


def euler_enu_flu_from_ned_frd(roll, pitch, yaw):
    """ROS angles (FLU in ENU) of MAVLink ``ATTITUDE`` angles (FRD in NED) [rad]; same map."""
    return euler_ned_frd_from_enu_flu(roll, pitch, yaw)
