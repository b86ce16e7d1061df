# Measured state of the robot and the scene, published by the sim or the hardware bridge.

# stamp: time of the measurement; frame_id: robot base frame every pose below is expressed in.
std_msgs/Header header
# Episode the robot is in (the one of the last /robot/reset).
uint32 episode
# Number of targets executed in this episode; 0 right after a reset.
uint32 step
# header.stamp of the last /robot/target_pose executed (zero after a reset); lets the engine pair
# this state with the step that produced the target.
builtin_interfaces/Time target_stamp
# Pose of the controlled tool frame (the thermos tip for pouring) in the base frame.
geometry_msgs/Pose tool_pose
# Names of the scene frames in object_poses, e.g. "mug_tip".
string[] object_names
# Poses of the scene frames named in object_names, in the base frame.
geometry_msgs/Pose[] object_poses
# Joint positions, velocities and efforts of the arm.
sensor_msgs/JointState joint_state
# True when the arm or the held object touches something it must not (table, mug).
bool collision
# True when part of the payload left the held container and did not land in the target.
bool spill
# True when the task's success condition holds (both balls in the mug).
bool success
# True when the episode reached its step limit.
bool timeout
# Free text describing the event flags set above (e.g. "link7 touched table"); empty when none.
string event_detail
