"""Independent checks of a plan from the files it names: nothing of the planner is imported.

`scene` loads what a plan names (the mesh through trimesh, the URDF through its own reader and forward kinematics, the
hand from the plan's gripper object), `contact` measures a finger pad against the part's triangles,
`checks` holds the box and capsule geometry, and `plan_checks.check_plan` runs every check of a plan.
"""
