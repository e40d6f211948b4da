# Family "puma_far_corner" (scripts/tasks/families/): three parts of one product handled by one PUMA 560
# cell. The 0.8 x 0.8 m table stands fixed in front of the robot and H starts near its far corner, at the
# edge of the arm's reach (as scripts/tasks/layout/l_bracket_far_corner.yaml). The files differ only in
# the part, the start grasp and the goal grasps: `regrasp layout` optimises the cell for all three.
object: builtin:l_bracket
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.88, 0.33, 0.35], size: [0.8, 0.8], center: [0.55, 0.0]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 0, theta_deg: 40}
goal:
  grasp: {class: 3, theta_deg: [80, 100]}
