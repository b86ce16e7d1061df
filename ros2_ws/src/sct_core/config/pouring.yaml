# Shared Control Template for pouring (paper Fig. 2 and Table I).
#
# The tool is the thermos tip (centre of the opening of the thermos held at the flange); the
# target is the mug tip (centre of the mug rim).  All poses are in the robot base frame,
# z up.  Lengths are in m, angles in degrees, speeds per RL step (e.g. 0.1 s).
# The package README explains every key; `load_template('pouring', parameters={...})` or the
# node's `template_overrides` parameter override the values below.
name: pouring
description: >-
  Carry the thermos upright to the mug (Translational), tilt it towards the mug while
  approaching (Tilt), then pour by tilting with a bounded angle (Pour).
inputs: 3
tool:
  up_axis: +z              # the thermos tip's z axis points out of the opening
  length: $thermos_length  # the thermos body: a cylinder from the tip along -z ...
  radius: $thermos_radius  # ... of this radius (the tool-aware constraints use it)
target_frame: mug_tip      # observation: thermos tip pose in the mug tip frame

parameters:
  # -- the held thermos (tip = centre of its opening, body below it when upright)
  thermos_length: 0.15      # m, opening to outer bottom
  thermos_radius: 0.038     # m, outer radius (the wall's ring of boxes reaches 37.7 mm)
  # -- speeds (per step)
  step_translation: 0.025   # m per step at |a_i| = 1, Translational and Tilt
  max_translation: 0.025    # m per step, norm limit of the translation
  max_step_translation: 0.03   # m, largest move of a step's target from the measured pose
  max_step_rotation_deg: 10.0  # deg, largest turn of a step's target from the measured pose
  pour_z_step: 0.002        # m per step at |a3| = 1 in Pour: slow, for a ball leaving while the
                            # thermos moves up or down bounces out of the mug (scripted pours
                            # with a random z input: 5 of 100 spilled at 1 cm per step, 1 at 2 mm)
  tilt_rate_deg: 3.0        # deg per step for a unit scalar projection in Pour
  # -- the pour band: from pour_band_from_deg of tilt on (where the balls start to roll out)
  # the tilt input's range maps onto 1.75-2 deg per step, so the pour goes on.  The balls
  # leave ~2 deg apart: slower (1 deg per step, or stopping and going on) the second comes
  # down on the first as it bounces back up and knocks it out; faster (over 2 deg per step)
  # they leave fast enough to bounce out (bench/pour_envelope.py).
  pour_band_from_deg: 90.0
  pour_rate_min_deg: 1.75
  pour_rate_max_deg: 2.0
  # -- thresholds of the FSM (distance thermos tip to mug tip)
  tilt_distance: 0.20       # Translational -> Tilt below this (m); the tilt starts here
  untilt_distance: 0.22     # Tilt -> Translational above this (m), hysteresis 2 cm
  # -- Tilt -> Pour: the tip within pour_radius of the pour ring, the horizontal circle
  # pour_height above the mug tip at pour_offset from the mug axis (the same from every side
  # of the mug).  Tilted past ~100 deg the balls roll the length of the bore and leave the
  # opening at 0.35-0.55 m/s towards the mug axis, so they come down some 3-4 cm further in:
  # from over the ring they land in the 70 mm bore (bench/pour_envelope.py maps the outcome of
  # pours over entry points).
  pour_height: 0.12         # m
  pour_offset: 0.025        # m
  pour_radius: 0.03         # m
  # -- Pour keeps the pour where the balls land: the tip's distance from the mug axis within
  # [pour_band_min, pour_band_max] around pour_offset (Pour has no sideways input, so this
  # acts only on entering; it moves the tip radially, so the direction to the mug is kept),
  # and the tip at most pour_ceiling over the mug tip: balls leaving from higher come down
  # fast enough to bounce out (restitution ~0.86), and the second one onto the first; the
  # clearances below keep the tilted thermos from going lower, so Pour keeps a 1-2 cm band.
  pour_band_min: 0.02       # m
  pour_band_max: 0.03       # m
  pour_ceiling: 0.055       # m
  # -- tilt
  approach_tilt_deg: 60.0   # tilt at tilted_distance in Tilt (0 at tilt_distance); balls stay in
  tilted_distance: 0.08     # tip to mug tip distance (m) where the Tilt state's tilt is complete
  pour_tilt_max_deg: 135.0  # bound on the tilt in Pour; Pour's distance is this minus the tilt
  pour_tilt_min_deg: 0.0    # no tilting away from the mug in Pour
  # -- scene and clearances
  table_offset: -0.095      # table top relative to the mug tip (the mug is 95 mm tall)
  table_clearance: 0.02     # every point of the thermos at least this above the table (m)
  mug_radius: 0.055         # around the mug axis the thermos stays over the rim (m): the
                            # outer radius 41.6 mm (the wall's ring of boxes) + 13 mm, so a
                            # thermos passing beside the rim keeps its distance sideways too
  mug_clearance: 0.01       # every point of the thermos this above the rim when over the mug
                            # in Pour, which moves slowly (tilt <= 3 deg, z <= 2 mm per step)
  approach_mug_clearance: 0.035  # the same in Translational and Tilt: a step there moves up to
                            # 2.5 cm and 12 deg, and the way to a target passes closer to the
                            # rim than the target itself
  tip_keepout_radius: 0.085 # the tip alone: kept out of this cylinder around the mug axis ...
  upright_tip_clearance: 0.16  # ... below rim + this while upright (thermos length + 1 cm)
  tilted_tip_clearance: 0.04   # ... below rim + this while tilted (radius + 0.3 cm)
  workspace_min: [0.2, -0.7, -0.5]  # box the thermos tip stays in (base frame, m)
  workspace_max: [1.0, 0.7, 1.2]

initial_state: translational

# No step's target lies further than this from the measured tool pose: where the constraints
# would move the target more (the Tilt ramp turns the thermos 5 deg per cm; the lifts raise it
# where the tilted body passes over the rim), the step's action is scaled down until the
# constrained target stays within it.  The robot then follows every target within its
# speed limits in one step, and the way there stays close to the (safe) target.
step_limit: {translation: $max_step_translation, rotation_deg: $max_step_rotation_deg}

# Constraint order in every state: position constraints on the tip first, then the
# orientation, then the lifts that keep the whole thermos above the table and the mug (they
# read the orientation).  In Tilt the tilt depends on the distance, which a lift changes:
# the engine solves that state's height jointly (see the README).
states:
  translational:
    description: a1, a2, a3 -> x, y, z translation; thermos upright, above table and mug
    input_mapping:
      - type: translation
        inputs: [0, 1, 2]
        axes: [x, y, z]
        gain: $step_translation
        max_step: $max_translation
    constraints:
      - {type: workspace_box, name: workspace, min: $workspace_min, max: $workspace_max}
      - {type: above_object, name: tip_around_mug, frame: mug_tip,
         radius: $tip_keepout_radius, clearance: $upright_tip_clearance}
      - {type: keep_upright, name: upright}
      - {type: min_height, name: above_table, body: tool, frame: mug_tip,
         offset: $table_offset, clearance: $table_clearance}
      - {type: above_object, name: above_mug, body: tool, frame: mug_tip,
         radius: $mug_radius, clearance: $approach_mug_clearance}
    distance: {type: frame_distance, name: tip_distance, target: mug_tip}
    transitions:
      - {to: tilt, when: below, threshold: $tilt_distance}

  tilt:
    description: a1, a2, a3 -> x, y, z translation; tilt towards the mug grows as it nears
    input_mapping:
      - type: translation
        inputs: [0, 1, 2]
        axes: [x, y, z]
        gain: $step_translation
        max_step: $max_translation
    constraints:
      - {type: workspace_box, name: workspace, min: $workspace_min, max: $workspace_max}
      - {type: above_object, name: tip_around_mug, frame: mug_tip,
         radius: $tip_keepout_radius, clearance: $tilted_tip_clearance}
      - type: tilt_towards
        name: tilt_with_distance
        target: mug_tip
        start_distance: $tilt_distance
        end_distance: $tilted_distance
        max_tilt_deg: $approach_tilt_deg
      - {type: min_height, name: above_table, body: tool, frame: mug_tip,
         offset: $table_offset, clearance: $table_clearance}
      - {type: above_object, name: above_mug, body: tool, frame: mug_tip,
         radius: $mug_radius, clearance: $approach_mug_clearance}
    # Progress in Tilt is the way to the pour ring, the region Pour starts from (fixed to the
    # mug tip: the paper's "distance thermos tip to mug tip" measured to where pouring starts).
    distance: {type: ring_distance, name: pour_ring_distance, target: mug_tip,
               radius: $pour_offset, height: $pour_height}
    transitions:
      - {to: pour, when: below, threshold: $pour_radius}
      - to: translational
        when: above
        threshold: $untilt_distance
        distance: {type: frame_distance, name: tip_distance, target: mug_tip}

  pour:
    description: a3 -> z translation; [a1 a2 0] -> tilt rate by scalar projection on the
      direction to the mug, within the pour band once the balls can leave; tilt bounded;
      below the pour ceiling, above table and mug
    input_mapping:
      - type: translation
        inputs: [2]
        axes: [z]
        gain: $pour_z_step
        max_step: $pour_z_step
      - type: tilt_rate
        inputs: [0, 1]
        target: mug_tip
        gain_deg: $tilt_rate_deg
        max_rate_deg: $tilt_rate_deg
        band_from_deg: $pour_band_from_deg
        band_min_deg: $pour_rate_min_deg
        band_max_deg: $pour_rate_max_deg
    constraints:
      - {type: workspace_box, name: workspace, min: $workspace_min, max: $workspace_max}
      - {type: radial_band, name: over_pour_ring, frame: mug_tip,
         min_radius: $pour_band_min, max_radius: $pour_band_max}
      - {type: max_height, name: pour_ceiling, frame: mug_tip, offset: $pour_ceiling}
      - {type: above_object, name: tip_around_mug, frame: mug_tip, lift_only: true,
         radius: $tip_keepout_radius, clearance: $tilted_tip_clearance}
      - {type: tilt_bound, name: tilt_bound, target: mug_tip, max_deg: $pour_tilt_max_deg,
         min_deg: $pour_tilt_min_deg}
      - {type: min_height, name: above_table, body: tool, frame: mug_tip,
         offset: $table_offset, clearance: $table_clearance}
      - {type: above_object, name: above_mug, body: tool, frame: mug_tip,
         radius: $mug_radius, clearance: $mug_clearance}
    # The paper's d = alpha grows while pouring; Eq. 5 needs a distance that shrinks with
    # progress, so Pour measures the tilt still missing to the bound: d = 135 deg - alpha.
    distance: {type: tilt_angle, name: remaining_tilt, target: mug_tip,
               goal_deg: $pour_tilt_max_deg}
    # No transition: Pour lasts until the episode ends (success, spill, collision, step
    # limit).  Leaving it while tilted would snap the tilt back to the Tilt state's profile.
    transitions: []
