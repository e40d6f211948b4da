# The paper's Figure 1 scene (scripts/tasks/l_bracket_fig1.yaml) for a Franka Emika Panda
# (builtin:panda: 7 joints, the Panda family's IK, kinematics.panda after He & Liu 2021: q7 sampled at
# ik_samples values per pose, the other six joints in closed form), its base on the floor at the world
# origin. `regrasp map` maps it; `regrasp plan` (and `--motions`) plans it as a regrasp-plan/3 (/4):
# joint vectors of 7 items (`--resolution 24,24` gives a one-regrasp plan in seconds).
#
# The same part, situations and table point as the UR5e's (scripts/tasks/ur5e_demo.yaml): the Panda's
# shoulder is 0.333 m up and it reaches ~0.855 m from there; H (0.45, 0, 0.15) puts the flange about
# 0.45 m out from the shoulder with the gripper pointing down, inside that reach in every φ.
object: builtin:l_bracket
robot: builtin:panda
ik_samples: 16                 # q7 samples per pose (1..16): 8 IK candidates each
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
