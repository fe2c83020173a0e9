"""State estimation for the robot agent: attitude, odometry, heading (docs/estimation.md)."""

from robot_agent.estimation.attitude_kf import KalmanAttitude
from robot_agent.estimation.estimator import DEFAULT_ATTITUDE_FILTER, Estimate, Estimator
from robot_agent.estimation.heading import heading_error
from robot_agent.estimation.madgwick import MadgwickAttitude
from robot_agent.estimation.odometry import TrackOdometry

__all__ = [
    "DEFAULT_ATTITUDE_FILTER",
    "Estimate",
    "Estimator",
    "KalmanAttitude",
    "MadgwickAttitude",
    "TrackOdometry",
    "heading_error",
]
