"""robots.mico.safety: no reading or command that cannot be trusted reaches the arm."""

from __future__ import annotations

import numpy as np
import pytest

from robots.mico.errors import ConfigError, InvalidTargetError, MicoError, TrackingError, UntrustedReading
from robots.mico.limits import ACCELERATION_LIMIT, HOME, JOINT_LOWER, JOINT_UPPER, VELOCITY_LIMIT
from robots.mico.safety import (
    AccelerationLimiter,
    ReadingGuard,
    TrackingMonitor,
    braking_limit,
    stopping_ramp,
)

DT = 0.01


def deg(*values: float) -> np.ndarray:
    return np.deg2rad(np.array(values, dtype=float))


def test_the_acceleration_limit_is_the_firmwares_200_deg_per_s2_on_every_joint():
    np.testing.assert_allclose(np.rad2deg(ACCELERATION_LIMIT), 200.0)


def test_the_errors_belong_to_the_mico_area():
    assert issubclass(UntrustedReading, MicoError) and issubclass(TrackingError, MicoError)


# ReadingGuard.


def test_a_reading_in_range_comes_back_unchanged():
    assert np.allclose(ReadingGuard().check(HOME, 0.0), HOME)


def test_a_range_limited_joint_read_a_turn_off_is_normalised_into_its_range():
    q = ReadingGuard().check(deg(0, 100, 440.8, 0, 0, 0), 0.0)
    assert np.rad2deg(q[2]) == pytest.approx(80.8)


def test_a_range_limited_joint_a_little_below_its_lower_limit_stays_there_not_a_turn_up():
    q = ReadingGuard().check(deg(0, 49.0, 100, 0, 0, 0), 0.0)
    assert np.rad2deg(q[1]) == pytest.approx(49.0)


def test_continuous_joints_keep_their_unwrapped_multi_turn_angle():
    q = ReadingGuard().check(deg(1000, 100, 100, -700, 0, 0), 0.0)
    assert np.rad2deg(q[[0, 3]]) == pytest.approx([1000.0, -700.0])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_non_finite_reading_is_refused_naming_the_joint(bad):
    q = HOME.copy()
    q[0] = bad
    with pytest.raises(UntrustedReading, match=r"joint_1 read .*finite") as info:
        ReadingGuard().check(q, 0.0)
    assert info.value.joint == "joint_1"


def test_a_huge_first_reading_of_a_continuous_joint_is_refused():
    q = HOME.copy()
    q[3] = 1e30
    with pytest.raises(UntrustedReading, match=r"joint_4 read 5.73e\+31 deg.*within \+-3600 deg"):
        ReadingGuard().check(q, 0.0)


def test_a_reading_outside_a_range_even_after_turns_are_taken_off_is_refused_with_the_range():
    with pytest.raises(UntrustedReading, match=r"joint_2 read 20.00 deg: outside its range 50 to 310 deg"):
        ReadingGuard().check(deg(0, 20, 100, 0, 0, 0), 0.0)


def test_a_jump_beyond_what_the_speed_allows_in_the_elapsed_time_is_refused():
    guard = ReadingGuard()
    guard.check(HOME, 0.0)
    q = HOME.copy()
    q[4] += np.deg2rad(5.0)  # 48 deg/s for 10 ms is 0.48 deg, plus the 2 deg margin
    with pytest.raises(UntrustedReading, match=r"joint_5 read .* 5.00 deg from its reading 10 ms before"):
        guard.check(q, DT)


def test_the_same_jump_after_long_enough_is_a_possible_motion():
    guard = ReadingGuard()
    guard.check(HOME, 0.0)
    q = HOME.copy()
    q[4] += np.deg2rad(5.0)
    assert np.allclose(guard.check(q, 0.1), q)


def test_a_turn_wrap_of_a_ranged_joint_is_not_a_jump():
    guard = ReadingGuard()
    guard.check(deg(0, 100, 80.8, 0, 0, 0), 0.0)
    assert np.rad2deg(guard.check(deg(0, 100, 440.8, 0, 0, 0), DT)[2]) == pytest.approx(80.8)


def test_after_reset_a_far_reading_is_judged_without_the_jump():
    guard = ReadingGuard()
    guard.check(HOME, 0.0)
    guard.reset()
    assert np.allclose(guard.check(HOME + 0.5 * (JOINT_UPPER - HOME).clip(0, 0.1), DT)[1:3], (HOME + 0.5 * (JOINT_UPPER - HOME).clip(0, 0.1))[1:3])


def test_a_guard_of_wrong_limits_is_refused_at_construction():
    with pytest.raises(ConfigError, match=r"velocity_limit must have shape \(6,\)"):
        ReadingGuard(velocity_limit=np.ones(5))


# TrackingMonitor.


def follow(monitor: TrackingMonitor, v: np.ndarray, seconds: float, moves: bool, q0=HOME) -> float:
    """Streams ``v`` for ``seconds``; the arm follows it if ``moves``; returns the time reached."""
    q = q0.copy()
    t = 0.0
    for _ in range(int(round(seconds / DT))):
        monitor.update(v, q, t)
        t += DT
        if moves:
            q = q + v * DT
    return t


def test_a_joint_that_follows_its_command_is_never_a_tracking_error():
    v = VELOCITY_LIMIT * np.array([1, -1, 1, -1, 1, -1])
    follow(TrackingMonitor(), v, 3.0, moves=True)


def test_a_joint_lagging_one_cycle_behind_is_not_a_tracking_error():
    monitor = TrackingMonitor()
    v = -VELOCITY_LIMIT
    q = HOME.copy()
    for k in range(300):
        monitor.update(v, q, k * DT)
        if k >= 3:  # moves, three cycles late
            q = q + v * DT
    assert np.abs(monitor.error).max() < monitor.bound


def test_a_frozen_reading_under_a_commanded_motion_is_a_tracking_error_within_half_a_second():
    v = np.zeros(6)
    v[3] = -np.deg2rad(48.0)
    monitor = TrackingMonitor()
    with pytest.raises(TrackingError, match=r"joint_4's reading is \d+.\d deg off the commanded motion") as info:
        follow(monitor, v, 0.5, moves=False)
    assert info.value.joint == "joint_4"


def test_a_joint_still_without_a_command_is_never_a_tracking_error():
    follow(TrackingMonitor(), np.zeros(6), 2.0, moves=False)


def test_a_frozen_reading_under_moving_position_targets_is_a_tracking_error():
    monitor = TrackingMonitor()
    q = HOME.copy()
    with pytest.raises(TrackingError, match="joint_1"):
        for k in range(60):
            target = q.copy()
            target[0] += 0.5 * VELOCITY_LIMIT[0] * DT  # one half-speed step ahead of the reading
            monitor.update_target(target, q, k * DT)


def test_position_targets_that_are_reached_are_never_a_tracking_error():
    monitor = TrackingMonitor()
    q = HOME.copy()
    for k in range(200):
        target = q + VELOCITY_LIMIT * DT
        monitor.update_target(target, q, k * DT)
        q = target


# AccelerationLimiter.


def test_a_step_to_full_speed_is_ramped_at_the_acceleration_limit():
    limiter = AccelerationLimiter()
    first = limiter.limit(VELOCITY_LIMIT, DT)
    np.testing.assert_allclose(first, ACCELERATION_LIMIT * DT)
    for _ in range(100):
        v = limiter.limit(VELOCITY_LIMIT, DT)
    np.testing.assert_allclose(v, VELOCITY_LIMIT)


def test_a_reversal_changes_each_velocity_by_at_most_the_acceleration_limit_per_point():
    limiter = AccelerationLimiter()
    limiter.reset(VELOCITY_LIMIT)
    previous = VELOCITY_LIMIT.copy()
    for _ in range(60):
        v = limiter.limit(-VELOCITY_LIMIT, DT)
        assert (np.abs(v - previous) <= ACCELERATION_LIMIT * DT + 1e-12).all()
        previous = v
    np.testing.assert_allclose(v, -VELOCITY_LIMIT)


def test_a_command_beyond_the_speed_limit_is_clipped_to_it():
    limiter = AccelerationLimiter()
    limiter.reset(VELOCITY_LIMIT)
    np.testing.assert_allclose(limiter.limit(10 * VELOCITY_LIMIT, DT), VELOCITY_LIMIT)


def test_a_non_finite_velocity_command_is_refused_and_the_last_velocity_kept():
    limiter = AccelerationLimiter()
    limiter.limit(VELOCITY_LIMIT, DT)
    kept = limiter.velocity.copy()
    with pytest.raises(InvalidTargetError, match="6 finite numbers"):
        limiter.limit(np.array([np.nan, 0, 0, 0, 0, 0]), DT)
    np.testing.assert_array_equal(limiter.velocity, kept)


def test_a_far_position_target_is_approached_with_bounded_velocity_changes():
    limiter = AccelerationLimiter()
    q = HOME.copy()
    far = HOME + 1.0
    previous_v = np.zeros(6)
    for _ in range(50):
        target = limiter.limit_target(far, HOME, DT)
        v = (target - q) / DT
        assert (np.abs(v - previous_v) <= ACCELERATION_LIMIT * DT + 1e-9).all()
        assert (np.abs(v) <= VELOCITY_LIMIT + 1e-9).all()
        q, previous_v = target, v


def test_a_non_finite_position_target_is_refused():
    with pytest.raises(InvalidTargetError):
        AccelerationLimiter().limit_target(np.full(6, np.inf), HOME, DT)


# stopping_ramp and braking_limit.


def test_a_stopping_ramp_decays_to_zero_within_the_acceleration_limit():
    v0 = VELOCITY_LIMIT * np.array([1, -1, 0.5, -0.2, 0, 1])
    ramp = stopping_ramp(v0, ACCELERATION_LIMIT, DT)
    steps = np.diff(np.vstack([v0, ramp]), axis=0)
    assert (np.abs(steps) <= ACCELERATION_LIMIT * DT + 1e-12).all()
    assert (np.abs(ramp[1:]) <= np.abs(ramp[:-1]) + 1e-12).all()
    np.testing.assert_array_equal(ramp[-1], 0.0)
    assert len(ramp) == int(np.ceil(np.max(np.abs(v0) / (ACCELERATION_LIMIT * DT))))  # the fastest joint sets it


def test_a_stopping_ramp_from_rest_is_one_zero_point():
    np.testing.assert_array_equal(stopping_ramp(np.zeros(6)), np.zeros((1, 6)))


def test_a_stopping_ramp_never_carries_a_non_finite_velocity():
    ramp = stopping_ramp(np.array([np.nan, np.inf, 0.3, 0, 0, 0]))
    assert np.isfinite(ramp).all()
    np.testing.assert_array_equal(ramp[:, :2], 0.0)


def test_a_joint_moving_at_its_braking_limit_stops_inside_its_range():
    q = np.deg2rad(np.array([0, 300, 100, 0, 0, 0], dtype=float))
    _, v_up = braking_limit(q)
    v0 = np.zeros(6)
    v0[1] = v_up[1]
    travel = v0 * DT + stopping_ramp(v0).sum(axis=0) * DT
    assert q[1] + travel[1] <= JOINT_UPPER[1]
    assert np.isinf(braking_limit(q)[1][0])


def test_bad_ramp_arguments_are_refused():
    with pytest.raises(ConfigError, match="dt and acceleration_limit must be > 0"):
        stopping_ramp(np.zeros(6), dt=0.0)
