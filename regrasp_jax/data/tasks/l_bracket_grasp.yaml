# The L-bracket held in grasp class 0 at 40°, to be brought into class 3 with the hand between 80° and 100°.
# The PUMA 560's base is at the origin (its shoulder about 0.67 m up); H is in front of it, within easy reach.
object: builtin:l_bracket
object_scale: 1.0
robot: builtin:puma560
gripper: builtin:parallel_jaw
robot_base: {xyz: [0, 0, 0], rpy_deg: [0, 0, 0]}
table: {point: [0.55, 0.0, 0.35], size: [0.6, 0.6]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 0, theta_deg: 40}
goal:
  grasp: {class: 3, theta_deg: [80, 100]}
