"""The agent's estimator: attitude + odometry + heading in one snapshot per frame.

Pure core, no I/O: ``Estimator.update(frame) -> Estimate``. See
docs/estimation.md for the models, the figures and why the default attitude
filter is the Kalman one.
"""

from __future__ import annotations

import math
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

# Level calibration (see Estimator.calibrate_level): the accelerometer is
# averaged with this time constant; the robot counts as still below these.
LEVEL_AVERAGE_TAU_S = 0.5
STILL_GYRO_RADPS = math.radians(2.0)
STILL_ACCEL_MPS2 = 0.3  # |‖f‖ − g|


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
        self._accel_mean: tuple[float, float, float] | None = None  # raw, averaged (τ above)
        self._gyro_mean_abs = 0.0
        self._accel_bias = (0.0, 0.0, 0.0)  # from calibrate_level, subtracted from every sample
        self.shock = ShockMeter(self.robot.imu.rate)

    def calibrate_level(self, max_tilt_rad: float) -> str | None:
        """Take the robot as level and still right now, and learn the accelerometer bias.

        The paper's environment has horizontal floors (§2.2) and every climb
        starts on one, so at arming the accelerometer should read (0, 0, g):
        what it reads beyond that is its bias (a 10 mg bias alone tilts the
        gravity reference by 0.57°, which no IMU-only filter can see). The
        bias is subtracted from every later sample and the attitude set level.
        Refused (returns the reason, changes nothing) when the averaged tilt
        exceeds ``max_tilt_rad`` (the floor is not level: a bias that large
        is not believable), or the robot is not still, or no frame arrived yet.
        """
        if self._accel_mean is None or not self.attitude_filter.initialised:
            return "no IMU data yet"
        ax, ay, az = self._accel_mean
        norm = math.sqrt(ax * ax + ay * ay + az * az)
        if self._gyro_mean_abs > STILL_GYRO_RADPS or abs(norm - G_MPS2) > STILL_ACCEL_MPS2:
            return "robot not still"
        tilt = math.acos(max(-1.0, min(1.0, az / norm)))
        if tilt > max_tilt_rad:
            return f"robot not level: tilted {math.degrees(tilt):.1f}° (at most {math.degrees(max_tilt_rad):.1f}°)"
        self._accel_bias = (ax, ay, az - G_MPS2)
        self.attitude_filter.set_level()
        self.last = replace(self.last, pitch_rad=0.0, roll_rad=0.0)
        return None

    @property
    def accel_bias(self) -> tuple[float, float, float]:
        """The accelerometer bias learnt by calibrate_level (m/s², body axes)."""
        return self._accel_bias

    def _track_stillness(self, frame: SensorFrame, dt: float) -> None:
        a = min(1.0, dt / LEVEL_AVERAGE_TAU_S)
        fx, fy, fz = frame.accel_mps2
        if self._accel_mean is None:
            self._accel_mean = (fx, fy, fz)
        else:
            mx, my, mz = self._accel_mean
            self._accel_mean = (mx + a * (fx - mx), my + a * (fy - my), mz + a * (fz - mz))
        wx, wy, wz = frame.gyro_radps
        self._gyro_mean_abs += a * (math.sqrt(wx * wx + wy * wy + wz * wz) - self._gyro_mean_abs)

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
        dt = 0.0 if self._last_stamp_s is None else t - self._last_stamp_s
        self._last_stamp_s = t
        self._track_stillness(frame, dt if dt > 0.0 else 1.0 / self.robot.imu.rate)
        bx, by, bz = self._accel_bias
        if bx or by or bz:
            fx, fy, fz = frame.accel_mps2
            frame = msgspec.structs.replace(frame, accel_mps2=(fx - bx, fy - by, fz - bz))
        pitch, roll = self.attitude_filter.update(frame)
        distance, speed, yaw_rate = self.odometry.update(t, frame.track_left_m, frame.track_right_m)
        bx, by, bz = self.attitude_filter.gyro_bias()
        wx, wy, wz = frame.gyro_radps
        pitch_rate, _ = tilt_rates((wx - bx, wy - by, wz - bz), up_in_body(pitch, roll))
        shock_peak = self.shock.update(t, frame.accel_mps2, pitch, roll)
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
