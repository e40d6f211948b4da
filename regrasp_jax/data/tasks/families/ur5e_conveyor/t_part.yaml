# Family "ur5e_conveyor" (scripts/tasks/families/): the cell of l_bracket.yaml here (UR5e, fixed
# 0.6 x 0.6 m table, H near its far corner); this part arrives held and leaves held in another grasp.
object: builtin:t_part
robot: builtin:ur5e
gripper: builtin:parallel_jaw
table: {point: [0.70, 0.25, 0.15], size: [0.6, 0.6], center: [0.45, 0.0]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 1, theta_deg: 20}
goal:
  grasp: {class: 4, theta_deg: [150, 210]}
