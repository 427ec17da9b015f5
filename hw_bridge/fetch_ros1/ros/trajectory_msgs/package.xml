<?xml version="1.0"?>
<package format="2">
  <name>trajectory_msgs</name>
  <version>0.0.0</version>
  <description>The trajectory_msgs definitions cmar uses, copied from Debian's ros-trajectory-msgs package.</description>
  <maintainer email="none@example.invalid">cmar</maintainer>
  <license>BSD-3-Clause</license>
</package>
