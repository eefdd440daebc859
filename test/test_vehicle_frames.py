"""ENU/FLU (REP 103) <-> NED/FRD conversions, checked against poses whose answer is known."""
import numpy as np
import pytest

from zeppelin_swarm.vehicles import frames as fr

Q_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])


def same_rotation(q1, q2):
    return np.allclose(q1, q2, atol=1e-12) or np.allclose(q1, -np.asarray(q2), atol=1e-12)


def test_world_vectors_known_points():
    # 1 m east, 2 m north, 3 m up is 2 m north, 1 m east, 3 m below the NED origin.
    np.testing.assert_array_equal(fr.ned_from_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(fr.enu_from_ned([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    # Climbing at 1 m/s is a negative NED z velocity.
    np.testing.assert_array_equal(fr.ned_from_enu([0.0, 0.0, 1.0]), [0.0, 0.0, -1.0])
    # Body: a rate about the left axis is minus a rate about the right axis.
    np.testing.assert_array_equal(fr.frd_from_flu([0.1, 0.2, 0.3]), [0.1, -0.2, -0.3])


def test_world_map_is_the_fixed_rotation_and_round_trips():
    rng = np.random.default_rng(3)
    v = rng.normal(size=(50, 3))
    np.testing.assert_array_equal(fr.ned_from_enu(v), v @ fr.R_NED_ENU.T)
    np.testing.assert_array_equal(fr.enu_from_ned(fr.ned_from_enu(v)), v)
    np.testing.assert_array_equal(fr.flu_from_frd(fr.frd_from_flu(v)), v)
    for R in (fr.R_NED_ENU, fr.R_FRD_FLU):
        np.testing.assert_allclose(R @ R.T, np.eye(3))
        assert np.isclose(np.linalg.det(R), 1.0)      # proper rotations, not reflections


@pytest.mark.parametrize('yaw_enu, yaw_ned', [
    (0.0, np.pi / 2),            # nose east in ROS is heading 90 deg in NED
    (np.pi / 2, 0.0),            # nose north
    (np.pi, -np.pi / 2),         # nose west
    (-np.pi / 2, np.pi),         # nose south
])
def test_heading_known_poses(yaw_enu, yaw_ned):
    q_enu = fr.quat_from_euler(0.0, 0.0, yaw_enu)
    q_ned = fr.quat_ned_frd_from_enu_flu(q_enu)
    assert same_rotation(q_ned, fr.quat_from_euler(0.0, 0.0, yaw_ned))
    roll, pitch, yaw = fr.euler_ned_frd_from_enu_flu(0.0, 0.0, yaw_enu)
    assert np.isclose(fr.wrap_angle(yaw - yaw_ned), 0.0) and roll == 0 and pitch == 0


def test_identity_enu_attitude_is_a_quarter_turn_in_ned():
    q_ned = fr.quat_ned_frd_from_enu_flu(Q_IDENTITY)
    assert same_rotation(q_ned, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])
    # The body's forward axis points east in both descriptions.
    R = fr.quat_to_matrix(q_ned)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


def test_nose_up_is_negative_flu_pitch_and_positive_frd_pitch():
    q_enu = fr.quat_from_euler(0.0, -0.3, 0.0)          # FLU: negative pitch raises the nose
    forward_enu = fr.quat_to_matrix(q_enu) @ [1.0, 0.0, 0.0]
    assert forward_enu[2] > 0
    roll, pitch, yaw = fr.euler_from_quat(fr.quat_ned_frd_from_enu_flu(q_enu))
    assert np.isclose(pitch, 0.3) and np.isclose(roll, 0.0) and np.isclose(yaw, np.pi / 2)


def test_attitude_maps_body_vectors_consistently():
    """For random attitudes: rotating a body vector in ROS frames equals doing it in MAVLink frames."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        b_flu = rng.normal(size=3)
        world_enu = fr.quat_to_matrix(q) @ b_flu
        q_ned = fr.quat_ned_frd_from_enu_flu(q)
        world_ned = fr.quat_to_matrix(q_ned) @ fr.frd_from_flu(b_flu)
        np.testing.assert_allclose(fr.enu_from_ned(world_ned), world_enu, atol=1e-12)
        assert same_rotation(fr.quat_enu_flu_from_ned_frd(q_ned), q)
        # The matrix identity the module states.
        np.testing.assert_allclose(fr.quat_to_matrix(q_ned),
                                   fr.R_NED_ENU @ fr.quat_to_matrix(q) @ fr.R_FRD_FLU, atol=1e-12)


def test_euler_map_agrees_with_quaternion_map():
    rng = np.random.default_rng(11)
    for _ in range(200):
        roll, yaw = rng.uniform(-np.pi, np.pi, size=2)
        pitch = rng.uniform(-1.4, 1.4)
        R_enu = rz(yaw) @ ry(pitch) @ rx(roll)
        np.testing.assert_allclose(fr.quat_to_matrix(fr.quat_from_euler(roll, pitch, yaw)), R_enu,
                                   atol=1e-12)
        e_ned = fr.euler_ned_frd_from_enu_flu(roll, pitch, yaw)
        R_ned = rz(e_ned[2]) @ ry(e_ned[1]) @ rx(e_ned[0])
        np.testing.assert_allclose(R_ned, fr.R_NED_ENU @ R_enu @ fr.R_FRD_FLU, atol=1e-12)
        back = fr.euler_enu_flu_from_ned_frd(*e_ned)
        np.testing.assert_allclose(fr.wrap_angle(np.subtract(back, (roll, pitch, yaw))), 0, atol=1e-12)
        np.testing.assert_allclose(
            fr.wrap_angle(np.subtract(fr.euler_from_quat(fr.quat_from_euler(roll, pitch, yaw)),
                                      (roll, pitch, yaw))), 0, atol=1e-9)


def test_matrix_to_quat_inverts_quat_to_matrix_all_branches():
    for q in ([1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0.5, 0.5, -0.5, 0.5]):
        q = np.array(q, dtype=float)
        assert same_rotation(fr.matrix_to_quat(fr.quat_to_matrix(q)), q)


def test_bad_shapes_are_refused_with_the_argument_name():
    with pytest.raises(ValueError, match='v_enu'):
        fr.ned_from_enu([1.0, 2.0])
    with pytest.raises(ValueError, match='non-zero'):
        fr.quat_to_matrix([0.0, 0.0, 0.0, 0.0])
