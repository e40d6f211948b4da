# builtin:hex_prism held in grasp class 2 at 90°, to end in class 5 with the hand angle in [300, 420]°.
object: builtin:hex_prism
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35]}
resolution: {theta: 72, phi: 72}
# The hex's grasps fall into two families that share no placement: end-to-end grasps (G0, G1) work only
# with the prism lying on a side, across-flats grasps (G2..G7) only with it standing on an end (lying on
# a side, the lower finger of an across-flats pinch hits the table). So this task regrasps within the
# across-flats family; asking for G0 -> G2 is infeasible, and `regrasp plan` says why.
start:
  grasp: {class: 2, theta_deg: 90}
goal:
  grasp: {class: 5, theta_deg: [300, 420]}
