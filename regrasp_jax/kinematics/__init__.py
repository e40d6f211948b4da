"""The arm: term algebra, the serial chain, URDF intake, the robot, and one module per IK family."""
