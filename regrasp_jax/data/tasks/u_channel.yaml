# builtin:u_channel held in grasp class 0 at 0°, to end in class 2 with the hand angle in [-30, 30]°.
object: builtin:u_channel
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 0, theta_deg: 0}
goal:
  grasp: {class: 2, theta_deg: [-30, 30]}
