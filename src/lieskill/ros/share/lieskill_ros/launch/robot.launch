<!-- A skill on a real robot whose Cartesian controller takes TwistStamped (or PoseStamped waypoints).
     Adapt the frames and the remappings to your robot's driver, then:
       roslaunch lieskill_ros robot.launch artifact:=/path/to/skill.lieskill
     Watch /lieskill/status and keep `rosservice call /lieskill/abort` at hand. -->
<launch>
  <arg name="artifact"/>
  <arg name="base_frame" default="base_link"/>
  <arg name="ee_frame" default="tool0"/>
  <arg name="target_frame" default="lieskill_target"/>  <!-- e.g. an RViz interactive marker's frame -->
  <arg name="twist_topic" default="/twist_controller/command"/>
  <arg name="pose_topic" default="/pose_controller/command"/>
  <arg name="gripper_topic" default="/gripper_controller/command"/>
  <arg name="command" default="twist"/>

  <node pkg="lieskill_ros" type="serve" name="lieskill" args="$(arg artifact)" output="screen" required="true">
    <param name="rate" value="100"/>
    <param name="base_frame" value="$(arg base_frame)"/>
    <param name="ee_frame" value="$(arg ee_frame)"/>
    <param name="target_frame" value="$(arg target_frame)"/>
    <param name="command" value="$(arg command)"/>
    <param name="twist_frame" value="base"/>
    <!-- safety: lower the artifact's velocity limits for a first run; stop on a pose older than 50 ms -->
    <param name="max_linear_velocity" value="0.1"/>
    <param name="max_angular_velocity" value="0.5"/>
    <param name="max_linear_acceleration" value="0.5"/>
    <param name="max_angular_acceleration" value="2.0"/>
    <param name="tf_timeout" value="0.05"/>
    <remap from="cmd_twist" to="$(arg twist_topic)"/>
    <remap from="cmd_pose" to="$(arg pose_topic)"/>
    <remap from="gripper_command" to="$(arg gripper_topic)"/>
  </node>
</launch>
