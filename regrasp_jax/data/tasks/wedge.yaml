# builtin:wedge held in face+edge class 2 (base and ridge) at 90°, to end in face+edge class 4 (sloped face and
# the far base edge) with the hand angle in [200, 300]°. The end-face pinches (G0, G1) share no placement
# with the face+edge grasps: they work only in placement P2, where no face+edge grasp fits.
object: builtin:wedge
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35]}
resolution: {theta: 72, phi: 72}
start:
  grasp: {class: 2, theta_deg: 90}
goal:
  grasp: {class: 4, theta_deg: [200, 300]}
