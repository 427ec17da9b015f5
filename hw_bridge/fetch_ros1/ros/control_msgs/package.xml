<?xml version="1.0"?>
<package format="2">
  <name>control_msgs</name>
  <version>0.0.0</version>
  <description>The control_msgs interfaces cmar uses (PointHead, FollowJointTrajectory), as ROS 1's control_msgs 1.5 defines them.</description>
  <maintainer email="none@example.invalid">cmar</maintainer>
  <license>BSD-3-Clause</license>
</package>
