# builtin:wedge held in grasp class 0 at 90°, to end in class 1 with the hand angle in [0, 90]°.
object: builtin:wedge
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 0, theta_deg: 90}
goal:
  grasp: {class: 1, theta_deg: [0, 90]}
