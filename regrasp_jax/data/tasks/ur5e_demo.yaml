# The paper's Figure 1 scene (scripts/tasks/l_bracket_fig1.yaml) for a Universal Robots UR5e
# (builtin:ur5e: the UR family's closed-form IK, kinematics.ur), its base on the floor at the world
# origin. The L-bracket lies on a conveyor on the back of its upright, boxed in by neighbouring parts
# 10 mm away: the arm can only pinch the base plate across its thickness from above. The assembly wants
# the part standing on its base in a fixture between two blocks 1 mm from its sides: only a pinch of the
# upright fits there, impossible at the pick. So one regrasp on the table (H, in front of the robot).
#
# The table point is lower than the PUMA's (its shoulder is 0.67 m up, the UR5e's 0.1625 m) and within
# the UR5e's 0.85 m reach with the gripper pointing down.
object: builtin:l_bracket
robot: builtin:ur5e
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
