# Written by scripts/make_catalogue.py: 24 parts, 4 layouts (regrasp sweep, docs/cli.md).
robot: builtin:puma560
gripper: builtin:parallel_jaw
table:
  point: [0.55, 0.0, 0.35]
  size: [0.6, 0.6]
resolution: {theta: 36, phi: 36}
layouts:
- {x: 0.5, y: -0.1, z: 0.35}
- {x: 0.6, y: -0.1, z: 0.35}
- {x: 0.5, y: 0.1, z: 0.35}
- {x: 0.6, y: 0.1, z: 0.35}
parts:
- {object: parts/m/*.stl}
- {object: parts/mm/*.stl, object_scale: 0.001}
- {object: parts/off/*.off}
