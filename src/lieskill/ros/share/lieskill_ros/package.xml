<?xml version="1.0"?>
<!-- The ROS package of lieskill's nodes, for roslaunch (no build step: the nodes are lieskill's CLI).
     Put its parent folder on ROS_PACKAGE_PATH: `lieskill serve` with its package-path option prints
     this folder (README, "Running on a ROS robot"). No double hyphen in here: XML comments forbid it. -->
<package format="2">
  <name>lieskill_ros</name>
  <version>0.1.0</version>
  <description>lieskill skill node (lieskill serve --ros) and fake robot (lieskill fake-robot)</description>
  <maintainer email="lieskill@example.invalid">lieskill developers</maintainer>
  <license>MIT</license>
  <exec_depend>rospy</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
</package>
