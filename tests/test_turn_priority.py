"""Turn-priority allocation of the wheel-servo torques (physics.adapter)."""

import numpy as np

from saatt_mj.physics.adapter import DiffDriveAdapter

KV, LIMIT = 95.0, 60.0


def _torques(targets, speeds):
    return np.clip(KV * (np.asarray(targets) - np.asarray(speeds)), -LIMIT, LIMIT)


def test_targets_within_the_torque_limit_are_unchanged():
    targets, speeds = np.array([5.0, 5.3]), np.array([4.9, 5.1])
    assert np.array_equal(DiffDriveAdapter.turn_priority(targets, speeds, KV, LIMIT), targets)


def test_a_stalled_chair_keeps_its_turning_torque():
    speeds = np.zeros(2)
    targets = np.array([7.0, 10.0])  # forward with a left turn; both servos would saturate
    assert np.allclose(_torques(targets, speeds), [LIMIT, LIMIT])  # no yaw moment at all
    out = DiffDriveAdapter.turn_priority(targets, speeds, KV, LIMIT)
    torques = KV * (out - speeds)
    assert np.all(np.abs(torques) <= LIMIT + 1e-9)
    assert torques[1] - torques[0] > 0.5 * LIMIT  # a real left-turning moment remains
    assert torques.sum() >= 0.0  # and it does not drive backwards


def test_turning_is_served_before_driving():
    speeds = np.zeros(2)
    targets = np.array([-2.0, 2.0])  # turn in place, wanted torques +-190 N m
    out = DiffDriveAdapter.turn_priority(targets, speeds, KV, LIMIT)
    torques = KV * (out - speeds)
    assert np.allclose(torques, [-LIMIT, LIMIT])
