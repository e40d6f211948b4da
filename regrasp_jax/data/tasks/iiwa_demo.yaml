# The paper's Figure 1 scene (scripts/tasks/l_bracket_fig1.yaml) for a KUKA LBR iiwa 14 R820
# (builtin:iiwa14: 7 joints, the SRS family's IK, kinematics.srs after Shimizu et al. 2008: the arm angle
# sampled at ik_samples values per pose, the seven joints in closed form at each), its base on the floor
# at the world origin. `regrasp map` maps it; `regrasp plan` (and `--motions`) plans it as a
# regrasp-plan/3 (/4): joint vectors of 7 items (`--resolution 24,24` gives a plan in seconds).
#
# The same part, situations and table point as the Panda's (scripts/tasks/panda_demo.yaml): the iiwa's
# shoulder is 0.36 m up and its wrist point reaches 0.82 m from there; H (0.45, 0, 0.15) puts the wrist
# point about 0.4 m out from the shoulder with the gripper pointing down, inside that reach in every φ.
object: builtin:l_bracket
robot: builtin:iiwa14
ik_samples: 16                 # arm-angle samples per pose (1..16): 8 IK candidates each
gripper: builtin:parallel_jaw
table: {point: [0.45, 0.0, 0.15], size: [0.4, 0.4]}
resolution: {theta: 72, phi: 72}
start:
  pick:
    # rpy [0, -90, 0] turns the object's +x up and its +z to world -x: the part occupies
    # x in [0.32, 0.38], y in [-0.47, -0.43], z in [0.20, 0.26], resting on the conveyor's top (z = 0.20).
    T_world_object: {xyz: [0.38, -0.45, 0.20], rpy_deg: [0, -90, 0]}
    obstacles:
      - box: {size: [0.40, 0.12, 0.20], xyz: [0.35, -0.45, 0.10]}    # conveyor, top at z = 0.20
      - box: {size: [0.08, 0.03, 0.08], xyz: [0.35, -0.405, 0.24]}   # neighbour on +y, 10 mm gap
      - box: {size: [0.08, 0.03, 0.08], xyz: [0.35, -0.495, 0.24]}   # neighbour on -y, 10 mm gap
goal:
  place:
    # Standing on its base: x in [0.32, 0.38], y in [0.43, 0.47], z in [0.20, 0.26].
    T_world_object: {xyz: [0.32, 0.45, 0.20], rpy_deg: [0, 0, 0]}
    obstacles:
      - box: {size: [0.12, 0.12, 0.20], xyz: [0.35, 0.45, 0.10]}     # fixture, top at z = 0.20
      - box: {size: [0.08, 0.03, 0.04], xyz: [0.35, 0.486, 0.22]}    # block on +y, 1 mm from the part
      - box: {size: [0.08, 0.03, 0.04], xyz: [0.35, 0.414, 0.22]}    # block on -y, 1 mm from the part
