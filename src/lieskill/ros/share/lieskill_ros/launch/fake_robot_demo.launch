<!-- A skill on the fake robot, no hardware needed:
       roslaunch lieskill_ros fake_robot_demo.launch artifact:=$PWD/demo-workspace/artifacts/swipe.lieskill
     then:  rosservice call /lieskill/start   ·   rostopic echo /lieskill/status   ·   rosservice call /lieskill/abort
     Optional target:  rosrun tf2_ros static_transform_publisher (or any broadcaster) of world → lieskill_target. -->
<launch>
  <arg name="artifact"/>
  <arg name="rate" default="100"/>
  <arg name="command" default="twist"/>           <!-- twist, pose or both -->
  <arg name="start" default="[0.6, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0]"/>
  <arg name="base_frame" default="world"/>
  <arg name="ee_frame" default="end_effector"/>
  <arg name="autostart" default="false"/>

  <node pkg="lieskill_ros" type="fake_robot" name="fake_robot" output="screen">
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="ee_frame" value="$(arg ee_frame)"/>
    <rosparam param="start" subst_value="true">$(arg start)</rosparam>
  </node>

  <node pkg="lieskill_ros" type="serve" name="lieskill" args="$(arg artifact)" output="screen" required="true">
    <param name="rate" value="$(arg rate)"/>
    <param name="command" value="$(arg command)"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="ee_frame" value="$(arg ee_frame)"/>
    <param name="autostart" value="$(arg autostart)"/>
  </node>
</launch>
