<?xml version="1.0"?>
<package format="2">
  <name>cmar_msgs</name>
  <version>1.0.0</version>
  <description>The open-container action cmar asks a lab's manipulation skill for.</description>
  <maintainer email="none@example.invalid">cmar</maintainer>
  <license>Apache-2.0</license>
  <depend>geometry_msgs</depend>
  <depend>actionlib_msgs</depend>
</package>
