# One policy action for one SCT step, sent by the learner to the SCT engine.

# stamp: when the learner produced the action; frame_id unused.
std_msgs/Header header
# Episode this action belongs to (set by /sct/reset_episode); actions of another episode are dropped.
uint32 episode
# Step index within the episode, starting at 0; a step already seen is dropped as a duplicate.
uint32 step
# Raw policy action, one entry per input of the template (3 for pouring, 6 for none), in [-1, 1].
float64[] action
# Who chose the action: the policy, or a person at the input device (teleop, a demonstration or
# an intervention).  The engine treats both alike; learner, bags and analysis tell them apart.
uint8 SOURCE_POLICY=0
uint8 SOURCE_PERSON=1
uint8 source
