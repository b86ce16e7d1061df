# "No SCT" template for the paper's RL-Shaped and RL-Sparse baselines: the 6-D action is an
# end-effector velocity for one step, with no active constraint.
name: none
description: >-
  a1..a3 -> linear velocity of the pivot (world axes), a4..a6 -> angular velocity (rotation
  vector, world axes, about the pivot: the thermos tip unless set); one state, no constraint.
inputs: 6
tool:
  up_axis: +z
target_frame: mug_tip

parameters:
  linear_step: 0.025      # m per step at |a_i| = 1 (same speed as the pouring template)
  angular_step_deg: 6.0   # deg per step at |a_i| = 1
  # The point the twist moves and turns about, in the thermos-tip frame (m).  [0, 0, 0]: the
  # tip, the frame the SCT moves too.  [-0.1, 0.0, -0.075]: the arm's flange that holds the
  # thermos (10 cm behind its axis along the flange axis, tip x, and 7.5 cm below the tip;
  # sct_sim/models/thermos.xml), so that a tilt also swings the tip, as a wrist tilting a held
  # flask does.
  pivot: [0.0, 0.0, 0.0]

initial_state: free

states:
  free:
    input_mapping:
      - type: twist
        inputs: [0, 1, 2, 3, 4, 5]
        linear_gain: $linear_step
        angular_gain_deg: $angular_step_deg
        pivot: $pivot
    constraints: []
    # Not used by the FSM (no transition); reported in the status for analysis and used by
    # the sct_* rewards if they are run with this template.
    distance: {type: frame_distance, name: tip_distance, target: mug_tip}
    transitions: []
