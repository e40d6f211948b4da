<?xml version="1.0"?>
<package format="2">
  <name>panda_description</name>
  <version>0.1.0</version>
  <description>The panda of regrasp_jax as a description package: URDF and collision meshes,
    written by scripts/make_robots.py from regrasp_jax/data/robots/panda.urdf.</description>
  <maintainer email="regrasp_jax@example.org">regrasp_jax</maintainer>
  <license>MIT</license>
  <buildtool_depend>catkin</buildtool_depend>
  <export/>
</package>
