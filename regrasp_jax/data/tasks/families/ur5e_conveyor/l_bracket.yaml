# Family "ur5e_conveyor" (scripts/tasks/families/): one UR5e cell, three parts. The L-bracket comes
# on a conveyor boxed in by neighbours and goes into a fixture (as scripts/tasks/ur5e_demo.yaml); the T
# part and the hex prism arrive held and leave held in another grasp. The 0.6 x 0.6 m table stands fixed
# and H starts near its far corner, at the edge of the arm's reach: `regrasp layout` moves the cell.
object: builtin:l_bracket
robot: builtin:ur5e
gripper: builtin:parallel_jaw
table: {point: [0.70, 0.25, 0.15], size: [0.6, 0.6], center: [0.45, 0.0]}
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
