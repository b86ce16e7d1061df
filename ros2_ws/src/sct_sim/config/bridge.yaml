# Parameters of sara_bridge (ros2 run sct_sim sara_bridge --ros-args --params-file bridge.yaml).
# Every value here is the node's default; change what your robot needs.  Poses are in the robot
# base frame, as x y z qx qy qz qw.  See docs/real-robot.md for the safety checklist.
sara_bridge:
  ros__parameters:
    # -- robot and topics
    robot_model: iiwa14              # 'iiwa14' (built-in, thermos tip) or a .urdf / .xml path
    tip_frame: thermos_tip           # tool frame reported as /robot/state tool_pose
    tip_parent_frame: ''             # set (e.g. flange) to add tip_frame when the model lacks it
    tip_offset: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]   # tip in tip_parent_frame
    # joint_names: [lbr_A1, lbr_A2, lbr_A3, lbr_A4, lbr_A5, lbr_A6, lbr_A7]  # driver's names
    joint_states_topic: /joint_states
    controller: /cartesian_motion_controller        # targets go to <controller>/target_frame
    target_topic: ''                                # explicit output topic overrides that
    base_frame: base
    control_rate: 100.0              # Hz, forwarded targets and /robot/state
    # -- the scene (fixed and measured on the real robot)
    object_names: [mug_tip]
    object_poses: [0.6, 0.0, 0.095, 0.0, 0.0, 0.0, 1.0]   # 7 values per name
    # -- safety layer
    box_min: [0.25, -0.60, 0.05]     # workspace box of the tool position (m)
    box_max: [0.95, 0.60, 1.10]
    max_translation: 0.004           # m per control period (0.4 m/s at 100 Hz)
    max_rotation: 0.02               # rad per control period (2 rad/s at 100 Hz)
    watchdog_timeout: 0.5            # s without a target -> hold the last safe pose
    joint_state_timeout: 0.5         # s without joint states -> hold, refuse targets
    # -- /robot/reset
    # home_pose: [0.73, 0.0, 0.59, 0.0, -0.0604, 0.0, 0.9982]  # empty: pose measured first
    home_speed: 0.05                 # m/s
    home_angular_speed: 0.2          # rad/s
    home_tolerance: 0.005            # m
    home_angular_tolerance: 0.02     # rad
    home_timeout: 60.0               # s
    confirm_reset: true              # wait for /robot/confirm_scene_reset (operator key r)
    confirm_timeout: 0.0             # s, 0 = wait as long as it takes
    diagnostics_rate: 2.0            # Hz
