"""Independent checks of a plan from the files it names (URDF through pytorch-kinematics, meshes through trimesh)."""
