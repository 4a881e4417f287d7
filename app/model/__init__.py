"""The robot model: geometry and settings, the URDF reader, kinematics (the paper's FK (1)-(4)
and IK (5)-(7)), the mass model, and the robot and servo libraries."""
