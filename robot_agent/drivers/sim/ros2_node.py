"""The simulated robot speaking ROS 2 (``stairpilot sim --ros2``): a mock of a robot running rmw_zenoh.

The same node as ``stairpilot sim`` (:mod:`robot_agent.drivers.sim.node`: one
real-time loop, the command gate and motor watchdog, truth, status, failures
and rerun on the stairpilot keys), with another :class:`~robot_agent.drivers.sim.node.Hardware`:
instead of the contract's msgpack keys it publishes what a real robot would
and obeys what a real robot's controllers would, with the names of the
profile's ``[ros2]`` table:

* ``sensor_msgs/JointState`` (the four joints: track sprockets as accumulated
  angles, flippers in the robot's joint convention) then ``sensor_msgs/Imu``
  (body frame, specific force, no orientation), both at the IMU rate with the
  same header stamp: the wall clock (ns since the epoch) at the node's start
  plus the simulation time, as a robot's ROS time would read. The joint state
  goes first, so the driver pairs each IMU sample with the joint state of the
  same instant.
* subscribed: ``cmd_vel`` (Twist or TwistStamped: skid steer, the profile's
  tread) and the flipper command (Float64MultiArray ``[front, rear]`` or a
  JointTrajectory's last point). Each message, whichever of the two, makes
  one command for the gate: the newest track speeds with the newest flipper
  targets (the measured angles until a flipper command came). So the
  watchdog is the simulator's: the profile's ``supervisor.driver_command_timeout_s``
  (0.2 s) without either -> tracks 0, flippers held, like ``diff_drive_controller``'s
  ``cmd_vel_timeout``.
  A message that does not decode is refused and counted as any bad command.

ROS 2 node: ``stairpilot_mock_robot`` in the profile's domain and namespace,
with its liveliness tokens (``MP`` for the two sensor topics with the sensor
QoS, ``MS`` for the two command topics) and rmw_zenoh's attachment on every
sample (:mod:`robot_agent.drivers.ros2.rmw`). Nothing of the ROS 2 driver is
used: its tests check these bytes against rosbags' own encoder.
"""

from __future__ import annotations

import math
import time

import zenoh

from robot_agent.drivers.gate import CommandGate
from robot_agent.drivers.ros2 import mapping as M
from robot_agent.drivers.ros2.rmw import RmwNode
from shared.messages import ActuatorCommand, SensorFrame
from shared.profiles import RobotProfile
from shared.realtime import HandoverQueue
from shared.ros2 import types as T
from shared.ros2.cdr import CdrError, deserialize, serialize
from shared.ros2.rmw_zenoh import SENSOR_QOS

NODE_NAME = "stairpilot_mock_robot"
CMD_VEL, FLIPPER = "cmd_vel", "flipper"
_NS_PER_S = 1_000_000_000


class Ros2Hardware:
    """The mock robot's ROS 2 topics (see the module doc); a :class:`Hardware` for ``run_node``."""

    def __init__(self, session: zenoh.Session, robot_id: str, robot: RobotProfile, queue: HandoverQueue,
                 *, epoch_ns: int | None = None) -> None:
        m = self._m = M.require_mapping(robot)
        self._epoch_ns = time.time_ns() if epoch_ns is None else epoch_ns
        self._cmd_vel_type, self._flipper_type = M.cmd_vel_typename(m), M.flipper_command_typename(m)
        M.warm_up(m)  # rosbags' codecs now, not in the first ticks
        self.node = RmwNode(session, m.domain_id, NODE_NAME, m.namespace)
        sensor = {"qos": SENSOR_QOS, "priority": zenoh.Priority.REAL_TIME, "express": False}  # as the sim's frames
        self.joint_states = self.node.publisher(m.joint_states_topic, T.JOINT_STATE, **sensor)
        self.imu = self.node.publisher(m.imu_topic, T.IMU, **sensor)
        # callbacks only queue the bytes: decoding and judging happen in the loop
        self.node.subscription(m.cmd_vel_topic, self._cmd_vel_type,
                               lambda s: queue.put((CMD_VEL, s.payload.to_bytes())))
        self.node.subscription(m.flipper_command_topic, self._flipper_type,
                               lambda s: queue.put((FLIPPER, s.payload.to_bytes())))
        self._tracks = (0.0, 0.0)
        self._flippers: tuple[float, float] | None = None
        self._measured = (math.nan, math.nan)

    @staticmethod
    def where(robot: RobotProfile, robot_id: str) -> str:
        m = M.require_mapping(robot)
        return (f"{m.joint_states_topic} (JointState) and {m.imu_topic} (Imu) in ROS 2 domain {m.domain_id}; "
                f"commands from {m.cmd_vel_topic} and {m.flipper_command_topic}")

    def stamp_ns(self, frame: SensorFrame) -> int:
        return self._epoch_ns + round(frame.stamp_s * _NS_PER_S)

    def publish(self, frame: SensorFrame) -> None:
        imu, js = M.robot_messages(frame, self._m, self.stamp_ns(frame))
        self.joint_states.put(serialize(js, T.JOINT_STATE))
        self.imu.put(serialize(imu, T.IMU))
        self._measured = (frame.flipper_front_rad, frame.flipper_rear_rad)

    def offer(self, gate: CommandGate, item: object, tick: int) -> str | None:
        which, payload = item  # type: ignore[misc]
        typename = self._cmd_vel_type if which == CMD_VEL else self._flipper_type
        try:
            msg = deserialize(payload, typename)
            if which == CMD_VEL:
                self._tracks = M.twist_track_speeds(msg, self._m)
            else:
                self._flippers = M.flipper_targets(msg, self._m)
        except CdrError as exc:
            return gate.refuse(str(exc))
        except (ValueError, IndexError) as exc:  # a flipper message without both joints
            return gate.refuse(f"{typename} without a target for both flipper joints ({exc})")
        front, rear = self._flippers if self._flippers is not None else self._measured
        return gate.offer_command(ActuatorCommand(seq=0, stamp_s=0.0, track_left_mps=self._tracks[0],
                                                  track_right_mps=self._tracks[1], flipper_front_rad=front,
                                                  flipper_rear_rad=rear), tick)

    def token_changes(self) -> list[tuple[str, bool]]:
        """None: a ROS 2 robot takes its commands from its own ROS graph (the ROS 2 driver pairs
        with the agent, robot_agent/drivers/ros2), not from a stairpilot agent directly."""
        return []

    def close(self) -> None:
        self.node.close()
