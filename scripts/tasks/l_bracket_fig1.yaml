# The paper's Figure 1 scene. The L-bracket lies on a conveyor on the back of its upright (base pointing
# up), boxed in by neighbouring parts; the assembly wants it standing on its base against a fixture wall.
# The neighbours are meant to leave only grasps the assembly cannot use, so one regrasp on the table
# (H, in front of the robot) is needed. Obstacle sizes and positions are first guesses, to be tuned.
#
# Object frame (builtin:l_bracket): origin at the outer corner of the bend, base 60 mm along +x,
# upright 60 mm along +z, 40 mm deep along y (centred), both 10 mm thick.
object: builtin:l_bracket
robot: builtin:puma560
gripper: builtin:parallel_jaw
table: {point: [0.55, 0.0, 0.35], size: [0.6, 0.6]}
resolution: {theta: 360, phi: 360}
start:
  pick:
    # rpy [0, -90, 0] turns the object's +x up and its +z to world -x: the part occupies
    # x in [0.32, 0.38], y in [-0.47, -0.43], z in [0.30, 0.36], resting on the conveyor's top (z = 0.30).
    T_world_object: {xyz: [0.38, -0.45, 0.30], rpy_deg: [0, -90, 0]}
    obstacles:
      - box: {size: [0.40, 0.12, 0.30], xyz: [0.35, -0.45, 0.15]}    # conveyor, top at z = 0.30
      - box: {size: [0.08, 0.03, 0.08], xyz: [0.35, -0.405, 0.34]}   # neighbour on +y, 10 mm gap
      - box: {size: [0.08, 0.03, 0.08], xyz: [0.35, -0.495, 0.34]}   # neighbour on -y, 10 mm gap
goal:
  place:
    # Upright on its base: x in [0.32, 0.38], y in [0.43, 0.47], z in [0.30, 0.36].
    T_world_object: {xyz: [0.32, 0.45, 0.30], rpy_deg: [0, 0, 0]}
    obstacles:
      - box: {size: [0.12, 0.12, 0.30], xyz: [0.35, 0.45, 0.15]}     # fixture, top at z = 0.30
      - box: {size: [0.04, 0.12, 0.10], xyz: [0.299, 0.45, 0.35]}    # wall 1 mm behind the upright
