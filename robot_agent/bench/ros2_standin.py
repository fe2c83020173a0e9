"""The ROS side of ``stairpilot bench latency --ros2``: a level robot at rest that speaks ROS 2,
and a watcher of the agent's own actuator commands (the direct path) in the same process.

:class:`StandInRosRobot` is :class:`robot_agent.bench.latency.StandInDriver` as a ROS 2 robot
would be: ``sensor_msgs/JointState`` then ``sensor_msgs/Imu`` at the IMU rate on the
profile's topics (rmw_zenoh keys and attachments), ``cmd_vel`` and the flipper command
subscribed; the flippers follow their targets at once, the belts integrate the Twist.
It records when the first zero Twist arrives after :meth:`watch_stop`: the ROS end of an abort.
:class:`ActuatorWatch` records the same for the agent's ``ActuatorCommand`` on ``hw/actuators``.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from shared.messages import ActuatorCommand, SensorFrame
from robot_agent.bench.latency import IMU_LSB_MPS2

STAND_IN_FLIPPER_RAD = 0.5  # the stand-in robot's flippers start here (rad), as StandInDriver's
NODE_NAME = "stairpilot_bench_robot"


class _StopWatch:
    """moving: the newest command drives the tracks; stopped_at: the first still one after watch_stop()."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._watch_from: float | None = None
        self.stopped_at: float | None = None
        self.moving = False

    def watch_stop(self, from_s: float) -> None:
        with self._lock:
            self._watch_from, self.stopped_at = from_s, None

    def _seen(self, now: float, still: bool) -> None:
        with self._lock:
            self.moving = not still
            if still and self._watch_from is not None and self.stopped_at is None and now >= self._watch_from:
                self.stopped_at = now


class ActuatorWatch(_StopWatch):
    """The agent's commands on ``hw/actuators`` as they arrive here (the direct path's end)."""

    def __init__(self, session: Any, robot_id: str) -> None:
        from shared import keys

        super().__init__()
        self._sub = session.declare_subscriber(keys.actuators(robot_id), self._on_command)

    def _on_command(self, sample: Any) -> None:  # zenoh thread
        from shared.wire import decode

        now = time.perf_counter()
        cmd = decode(sample.payload, ActuatorCommand)
        self._seen(now, cmd.track_left_mps == 0.0 and cmd.track_right_mps == 0.0)

    def close(self) -> None:
        self._sub.undeclare()


class StandInRosRobot(_StopWatch):
    """A level ROS 2 robot at rest (see the module doc)."""

    def __init__(self, session: Any, robot: Any) -> None:
        import zenoh

        from robot_agent.drivers.ros2 import mapping as M
        from robot_agent.drivers.ros2.rmw import RmwNode
        from shared.ros2 import types as T
        from shared.ros2.rmw_zenoh import SENSOR_QOS

        super().__init__()
        self._M, self._T = M, T
        m = self._m = M.require_mapping(robot)
        self.rate_hz = robot.imu.rate
        self.node = RmwNode(session, m.domain_id, NODE_NAME, m.namespace)
        sensor = {"qos": SENSOR_QOS, "priority": zenoh.Priority.REAL_TIME, "express": True}
        self._js = self.node.publisher(m.joint_states_topic, T.JOINT_STATE, **sensor)
        self._imu = self.node.publisher(m.imu_topic, T.IMU, **sensor)
        self._cmd_vel_type, self._flipper_type = M.cmd_vel_typename(m), M.flipper_command_typename(m)
        M.warm_up(m)  # rosbags' codecs now: built at the first samples they would delay them ~10 ms
        self.node.subscription(m.cmd_vel_topic, self._cmd_vel_type, self._on_cmd_vel)
        self.node.subscription(m.flipper_command_topic, self._flipper_type, self._on_flipper)
        self._flippers = (STAND_IN_FLIPPER_RAD, STAND_IN_FLIPPER_RAD)
        self._speeds = (0.0, 0.0)
        self._tracks = [0.0, 0.0]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stand-in-ros-robot", daemon=True)

    def _on_cmd_vel(self, sample: Any) -> None:  # zenoh thread
        from shared.ros2.cdr import deserialize

        now = time.perf_counter()
        left, right = self._M.twist_track_speeds(deserialize(sample.payload.to_bytes(), self._cmd_vel_type), self._m)
        with self._lock:
            self._speeds = (left, right)
        self._seen(now, left == 0.0 and right == 0.0)

    def _on_flipper(self, sample: Any) -> None:  # zenoh thread
        from shared.ros2.cdr import deserialize

        targets = self._M.flipper_targets(deserialize(sample.payload.to_bytes(), self._flipper_type), self._m)
        with self._lock:
            self._flippers = targets

    def _run(self) -> None:
        from shared.ros2.cdr import serialize

        period = 1.0 / self.rate_hz
        start, epoch_ns = time.monotonic(), time.time_ns()
        k = 0
        while not self._stop.is_set():
            k += 1
            with self._lock:
                front, rear = self._flippers
                self._tracks[0] += self._speeds[0] * period
                self._tracks[1] += self._speeds[1] * period
                left, right = self._tracks
            lsb = IMU_LSB_MPS2 * ((k * 7) % 3 - 1)  # a real IMU's flicker: bit-identical readings hold (imu_stuck)
            frame = SensorFrame(seq=k, stamp_s=k * period, accel_mps2=(lsb, 0.0, 9.80665 - lsb),
                                gyro_radps=(0.0, 0.0, lsb * 1e-3),
                                track_left_m=left, track_right_m=right, flipper_front_rad=front, flipper_rear_rad=rear)
            imu, js = self._M.robot_messages(frame, self._m, epoch_ns + round(k * period * 1e9))
            self._js.put(serialize(js, self._T.JOINT_STATE))
            self._imu.put(serialize(imu, self._T.IMU))
            self._stop.wait(max(0.0, start + k * period - time.monotonic()))

    def start(self) -> StandInRosRobot:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.node.close()
