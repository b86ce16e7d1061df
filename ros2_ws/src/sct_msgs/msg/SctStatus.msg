# Result of one SCT step, published by the engine after the robot executed the step's target.

# stamp: time the status was computed; frame_id unused.
std_msgs/Header header
# Episode and step this status answers (the ones of the SctAction that produced it).
uint32 episode
uint32 step
# Name of the loaded template (e.g. "pouring", "none").
string template_name
# Name of the SCT state after this step, and the one the step started in.
string state
string previous_state
# Transition distance of the current state measured after the step (m or rad, per template).
float64 transition_distance
# Total reward of this step and its terms (names and values have the same length).
float64 reward
string[] reward_term_names
float64[] reward_terms
# Observation for the policy after the step (the tool pose in the target frame for pouring:
# x, y, z, then rotation vector).
float64[] observation
# True when any active constraint changed the mapped target in this step, and which ones did.
bool constraint_active
string[] constraints_acted
# The episode ended by a terminal event (success, spill, collision) or by the step limit.
bool terminated
bool truncated
# EpisodeOutcome.OUTCOME_* value for an ended episode, OUTCOME_NONE while it runs.
uint8 outcome
# The robot's state this status answers raised its spill flag.  Set with a collision in the
# same step too, where the outcome is the collision (the episode did both).
bool robot_spill
# Counters since the engine started: actions clamped into [-1, 1], actions rejected (NaN, inf,
# wrong length), messages dropped as stale, duplicate or of another episode.
uint32 actions_clamped
uint32 actions_rejected
uint32 messages_dropped
