"""The agent's estimator: attitude + odometry + heading in one snapshot per frame.

Pure core, no I/O: ``Estimator.update(frame) -> Estimate``. See
docs/estimation.md for the models, the figures and why the default attitude
filter is the Kalman one.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from typing import Literal

import msgspec
from msgspec.structs import replace

from shared.messages import SensorFrame
from shared.profiles import RobotProfile
from shared.units import G_MPS2

from robot_agent.estimation.attitude_kf import KalmanAttitude
from robot_agent.estimation.heading import heading_error
from robot_agent.estimation.madgwick import MadgwickAttitude
from robot_agent.estimation.odometry import TrackOdometry
from robot_agent.estimation.shock import ShockMeter
from robot_agent.estimation.tilt import tilt_rates, up_in_body

AttitudeFilterName = Literal["kalman", "madgwick"]
ATTITUDE_FILTERS: tuple[AttitudeFilterName, ...] = ("kalman", "madgwick")
DEFAULT_ATTITUDE_FILTER: AttitudeFilterName = "kalman"

# Level calibration (see Estimator.calibrate_level and docs/estimation.md). The
# accelerometer is averaged over the last LEVEL_WINDOW_S of frames (at least
# LEVEL_MIN_WINDOW_S of them); the stillness thresholds come from the profile's
# sensor noise model (robot.imu, robot.encoders), with these factors:
LEVEL_WINDOW_S = 2.0
LEVEL_MIN_WINDOW_S = 0.25
# Sample standard deviation per axis at most this many times the profile's white
# noise (density · √rate): a sensor up to 5x noisier than its datasheet passes (the
# simulator's "harsh" preset is 3x; over ≥ 50 samples the estimate is within 10 %),
# the vibration of driving or the rocking of a pushed robot does not.
STILL_NOISE_FACTOR = 5.0
# Change of the mean between the window's halves, and how far the gyro mean and the
# accelerometer's norm may sit from a still robot's, in standard errors of the mean
# (white noise) and in 1σ of the profile's constant biases: a 3x noisier sensor is
# then 5σ from a refusal, while a rotation of 0.3°/s over 2 s (a 0.6° change of
# gravity's direction) is refused.
STILL_DRIFT_FACTOR = 15.0
STILL_BIAS_FACTOR = 15.0
# Each track's encoder may count at most this many steps over the window: a still
# robot counts none, one creeping at 1 mm/s counts 40 (0.05 mm steps, 2 s).
STILL_TRACK_COUNTS = 4


class Estimate(msgspec.Struct, frozen=True):
    """What the robot knows about itself at one frame (SI). The defaults are a
    level robot at rest, for scripted tests."""

    t_s: float = 0.0  # stamp of the last frame folded in (robot time, s)
    pitch_rad: float = 0.0  # body x above horizontal, nose-up +
    roll_rad: float = 0.0  # body y above horizontal, left side up +
    pitch_rate_radps: float = 0.0  # dθp/dt from the bias-corrected gyro
    distance_m: float = 0.0  # belt travel along body x since mark_distance()/reset()
    speed_mps: float = 0.0  # belt speed along body x, + = forward
    heading_error_rad: float | None = None  # ϕ, + = yawed left; None off the slope
    flipper_front_rad: float = 0.0  # measured, as in the frame
    flipper_rear_rad: float = 0.0
    track_left_m: float = 0.0  # accumulated belt travel, as in the frame
    track_right_m: float = 0.0
    valid: bool = True  # False: this frame was unusable and skipped (values are the last good ones)
    yaw_rate_radps: float = 0.0  # from the belt difference, + = turning left (slip not seen)
    accel_g: float = 0.0  # ‖20 ms mean body acceleration‖ (g): specific force less g along the estimated up
    shock_peak_g: float = 0.0  # the largest accel_g of the last 0.5 s (estimation/shock.py)


def frame_is_finite(frame: SensorFrame) -> bool:
    """Every number of the frame finite: one sum, since any NaN or inf makes it non-finite
    (a sum of finite readings overflows only beyond 1e308, itself no sensor value)."""
    a, g = frame.accel_mps2, frame.gyro_radps
    try:
        return math.isfinite(frame.stamp_s + a[0] + a[1] + a[2] + g[0] + g[1] + g[2] + frame.track_left_m
                             + frame.track_right_m + frame.flipper_front_rad + frame.flipper_rear_rad)
    except (TypeError, IndexError):  # a frame built in code with something that is no number
        return False


class Estimator:
    """Gravity-referenced attitude, track odometry and heading error (eq. 8).

    ``attitude`` picks the attitude filter ("kalman": KalmanAttitude, the
    default; "madgwick": MadgwickAttitude, the paper's). ``heading_tolerance_rad``
    is how far the body tilt may be from θs for ϕ to be reported (default
    2·e_p of the profile). A missing, non-finite or non-advancing frame changes
    no state: ``update`` returns the last estimate with ``valid=False``; so
    does every frame before one whose accelerometer shows gravity (‖f‖ ≥ 1 m/s²).
    """

    def __init__(
        self,
        robot: RobotProfile,
        *,
        attitude: AttitudeFilterName = DEFAULT_ATTITUDE_FILTER,
        heading_tolerance_rad: float | None = None,
    ) -> None:
        if attitude not in ATTITUDE_FILTERS:
            raise ValueError(f"attitude filter {attitude!r} unknown; allowed: {', '.join(ATTITUDE_FILTERS)}")
        self.robot = robot
        self.attitude_filter_name: AttitudeFilterName = attitude
        self.heading_tolerance_rad = (
            2.0 * robot.controller.e_p if heading_tolerance_rad is None else heading_tolerance_rad
        )
        self.theta_s_rad = 0.0  # unset: no heading error
        self.reset()

    def reset(self) -> None:
        """Forget everything learnt from frames (the stair incline is kept)."""
        if self.attitude_filter_name == "kalman":
            self.attitude_filter: KalmanAttitude | MadgwickAttitude = KalmanAttitude(self.robot.imu)
        else:
            self.attitude_filter = MadgwickAttitude()
        self.odometry = TrackOdometry(self.robot.geometry.tread, self.robot.encoders.track_resolution)
        self._distance_mark_m = 0.0
        self.last = Estimate(valid=False)
        self._last_stamp_s: float | None = None
        # the last LEVEL_WINDOW_S of raw samples for the level calibration: (f, ω, tracks)
        self._window: deque[tuple[float, ...]] = deque(maxlen=max(2, round(LEVEL_WINDOW_S * self.robot.imu.rate)))
        self._accel_bias = (0.0, 0.0, 0.0)  # from calibrate_level, subtracted from every sample
        self.shock = ShockMeter(self.robot.imu.rate)

    def calibrate_level(self, max_tilt_rad: float) -> str | None:
        """Take the robot as level and still right now, and learn the accelerometer bias.

        The paper's environment has horizontal floors (§2.2) and every climb
        starts on one, so at arming the accelerometer should read (0, 0, g):
        what it reads beyond that, averaged over the last LEVEL_WINDOW_S, is its
        bias (a 10 mg bias alone tilts the gravity reference by 0.57°, which no
        IMU-only filter can see). The bias is subtracted from every later sample
        and the attitude set level. Refused (returns the reason, changes
        nothing) when no frame arrived yet or fewer than LEVEL_MIN_WINDOW_S of
        them, when the robot is not still (:meth:`stillness_problem`), or when
        the averaged tilt exceeds ``max_tilt_rad`` (the floor is not level: a
        bias that large is not believable).
        """
        if not self._window or not self.attitude_filter.initialised:
            return "no IMU data yet"
        need = max(2, round(LEVEL_MIN_WINDOW_S * self.robot.imu.rate))
        if len(self._window) < need:
            return (f"too few IMU samples to average: {len(self._window)} (at least {need}, "
                    f"{LEVEL_MIN_WINDOW_S:g} s)")
        still = self.stillness_problem()
        if still:
            return f"robot not still: {still}"
        ax, ay, az = _column_means(self._window, 0, 3)
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        tilt = math.acos(max(-1.0, min(1.0, az / norm)))
        if tilt > max_tilt_rad:
            return f"robot not level: tilted {math.degrees(tilt):.1f}° (at most {math.degrees(max_tilt_rad):.1f}°)"
        self._accel_bias = (ax, ay, az - G_MPS2)
        self.attitude_filter.set_level()
        self.last = replace(self.last, pitch_rad=0.0, roll_rad=0.0)
        return None

    def stillness_problem(self) -> str:
        """Why the robot does not look still over the calibration window ("" if it does).

        Thresholds from the profile's noise model (robot.imu, robot.encoders),
        each a named factor over what a still robot's sensors show
        (docs/estimation.md, "Level calibration"): σ_a, σ_g = noise density ·
        √rate per sample; N samples; b_a, b_g the constant biases' 1σ.

        * tracks: each encoder counted ≤ STILL_TRACK_COUNTS steps;
        * accelerometer and gyro: sample standard deviation per axis ≤
          STILL_NOISE_FACTOR · σ (vibration, rocking);
        * accelerometer: the mean of the window's second half within
          STILL_DRIFT_FACTOR · σ_a · √(4/N) of the first half's, per axis (a
          slow rotation turns gravity);
        * gyro: |mean| per axis ≤ STILL_BIAS_FACTOR · b_g + STILL_DRIFT_FACTOR ·
          σ_g / √N (a steady turn);
        * accelerometer: |‖mean‖ − g| ≤ STILL_BIAS_FACTOR · b_a ·√3 +
          STILL_DRIFT_FACTOR · σ_a / √N (a sustained acceleration).
        """
        w, imu, enc = self._window, self.robot.imu, self.robot.encoders
        n = len(w)
        span = n / imu.rate
        for i, side in ((6, "left"), (7, "right")):
            moved = abs(w[-1][i] - w[0][i])
            limit = STILL_TRACK_COUNTS * enc.track_resolution
            if moved > limit + 1e-12:
                return (f"{side} track moved {moved * 1000.0:.1f} mm in the last {span:.2f} s "
                        f"(still: at most {limit * 1000.0:.2f} mm)")
        sig_a = imu.accel_noise_density * math.sqrt(imu.rate)
        sig_g = imu.gyro_noise_density * math.sqrt(imu.rate)
        means = _column_means(w, 0, 6)
        for i, axis in enumerate(("x", "y", "z", "x", "y", "z")):
            sd = math.sqrt(sum((row[i] - means[i]) ** 2 for row in w) / (n - 1))
            sig, what, unit, k = (sig_a, "accelerometer", "m/s²", 1.0) if i < 3 else \
                (sig_g, "gyro", "°/s", math.degrees(1.0))
            if sd > STILL_NOISE_FACTOR * sig:
                return (f"{what} {axis} varies by {sd * k:.3g} {unit} (1σ over {span:.2f} s; still: at most "
                        f"{STILL_NOISE_FACTOR * sig * k:.3g})")
        half = n // 2
        first = _column_means(list(w)[:half], 0, 3)
        second = _column_means(list(w)[half:], 0, 3)
        drift_limit = STILL_DRIFT_FACTOR * sig_a * math.sqrt(4.0 / n)
        for i, axis in enumerate("xyz"):
            if abs(second[i] - first[i]) > drift_limit:
                return (f"accelerometer {axis} drifted {abs(second[i] - first[i]):.3g} m/s² within {span:.2f} s "
                        f"(still: at most {drift_limit:.3g}): the robot is turning")
        gyro_limit = STILL_BIAS_FACTOR * imu.gyro_bias + STILL_DRIFT_FACTOR * sig_g / math.sqrt(n)
        for i, axis in enumerate("xyz"):
            if abs(means[3 + i]) > gyro_limit:
                return (f"gyro {axis} reads {math.degrees(means[3 + i]):.2f}°/s (still: within "
                        f"±{math.degrees(gyro_limit):.2f}°/s)")
        ax, ay, az = means[0:3]
        off = abs(math.sqrt(ax * ax + ay * ay + az * az) - G_MPS2)
        accel_limit = STILL_BIAS_FACTOR * imu.accel_bias * math.sqrt(3.0) + STILL_DRIFT_FACTOR * sig_a / math.sqrt(n)
        if off > accel_limit:
            return (f"accelerometer reads {off:.2f} m/s² off g (still: at most {accel_limit:.2f}): "
                    "the robot is accelerating")
        return ""

    @property
    def accel_bias(self) -> tuple[float, float, float]:
        """The accelerometer bias learnt by calibrate_level (m/s², body axes)."""
        return self._accel_bias

    def set_stairs_incline(self, theta_s_rad: float) -> None:
        """θs (rad) of the flight for eq. (8); 0 clears it (no heading error)."""
        if not (math.isfinite(theta_s_rad) and 0.0 <= theta_s_rad < math.pi / 2):
            raise ValueError(f"stair incline {theta_s_rad!r} rad not allowed; expected 0 <= θs < π/2")
        self.theta_s_rad = theta_s_rad

    def mark_distance(self) -> None:
        """Zero ``distance_m`` here (the FSM measures travel within a phase, eq. 14)."""
        self._distance_mark_m = self.odometry.distance_m()
        self.last = replace(self.last, distance_m=0.0)

    def update(self, frame: SensorFrame | None) -> Estimate:
        if frame is None or not frame_is_finite(frame):
            self.last = replace(self.last, valid=False)
            return self.last
        t = frame.stamp_s
        if self._last_stamp_s is not None and t <= self._last_stamp_s:
            self.last = replace(self.last, valid=False)
            return self.last
        self._last_stamp_s = t
        a, w = frame.accel_mps2, frame.gyro_radps
        self._window.append((a[0], a[1], a[2], w[0], w[1], w[2], frame.track_left_m, frame.track_right_m))
        bx, by, bz = self._accel_bias
        if bx or by or bz:
            fx, fy, fz = frame.accel_mps2
            frame = msgspec.structs.replace(frame, accel_mps2=(fx - bx, fy - by, fz - bz))
        pitch, roll = self.attitude_filter.update(frame)
        distance, speed, yaw_rate = self.odometry.update(t, frame.track_left_m, frame.track_right_m)
        bx, by, bz = self.attitude_filter.gyro_bias()
        wx, wy, wz = frame.gyro_radps
        up = up_in_body(pitch, roll)  # once, for the rates and the shock
        pitch_rate, _ = tilt_rates((wx - bx, wy - by, wz - bz), up)
        shock_peak = self.shock.update_up(t, frame.accel_mps2, up)
        self.last = Estimate(
            t_s=t,
            pitch_rad=pitch,
            roll_rad=roll,
            pitch_rate_radps=pitch_rate,
            distance_m=distance - self._distance_mark_m,
            speed_mps=speed,
            heading_error_rad=heading_error(pitch, roll, self.theta_s_rad, self.heading_tolerance_rad),
            flipper_front_rad=frame.flipper_front_rad,
            flipper_rear_rad=frame.flipper_rear_rad,
            track_left_m=frame.track_left_m,
            track_right_m=frame.track_right_m,
            valid=self.attitude_filter.initialised,  # False until a frame showed where gravity is
            yaw_rate_radps=yaw_rate,
            accel_g=self.shock.value,
            shock_peak_g=shock_peak,
        )
        return self.last


def _column_means(rows: Sequence[tuple[float, ...]], start: int, stop: int) -> list[float]:
    """Means of columns start..stop−1 of a sequence of rows."""
    n = len(rows)
    return [sum(row[i] for row in rows) / n for i in range(start, stop)]
