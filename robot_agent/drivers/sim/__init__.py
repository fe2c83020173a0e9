"""The mock robot: a pymunk physics simulator of a 4-DOF tracked robot on stairs,
with body-frame IMU and encoder models, ground truth and failure judges.

Import from here: ``from robot_agent.drivers.sim import Simulator, Truth, Failure``.
"""

from robot_agent.drivers.sim.failures import Failure, FailureMode
from robot_agent.drivers.sim.simulator import Placement, Simulator
from robot_agent.drivers.sim.truth import Truth

__all__ = ["Failure", "FailureMode", "Placement", "Simulator", "Truth"]
