# A cell whose table point starts in a poor spot: the L-bracket task, but the 0.8 x 0.8 m table stands
# fixed in front of the PUMA 560 and H starts near its far corner, at the edge of the arm's reach.
# `regrasp layout` should move H to where one regrasp joins most pairs of grasp classes. At the
# starting H this task is infeasible (the goal grasp reaches no placement): the layout fixes that.
object: builtin:l_bracket
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.88, 0.33, 0.35], size: [0.8, 0.8], center: [0.55, 0.0]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 0, theta_deg: 40}
goal:
  grasp: {class: 3, theta_deg: [80, 100]}
