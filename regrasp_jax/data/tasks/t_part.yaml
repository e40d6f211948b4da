# builtin:t_part held in grasp class 1 at 20°, to end in class 4 with the hand angle in [150, 210]°.
object: builtin:t_part
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 1, theta_deg: 20}
goal:
  grasp: {class: 4, theta_deg: [150, 210]}
