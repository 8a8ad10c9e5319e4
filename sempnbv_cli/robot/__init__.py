"""The xArm6 model of the NBV episodes: kinematics, IK and reachability, joint-move and system-time models."""

from sempnbv_cli.robot.arm import ArmModel, IKSolution, lift_on_meridian, mount_transform
from sempnbv_cli.robot.motion import trapezoid_time_s
from sempnbv_cli.robot.timing import SystemTimeModel, even_space_sequence, sequence_move_times_s

__all__ = ["ArmModel", "IKSolution", "SystemTimeModel", "even_space_sequence", "lift_on_meridian",
           "mount_transform", "sequence_move_times_s", "trapezoid_time_s"]
