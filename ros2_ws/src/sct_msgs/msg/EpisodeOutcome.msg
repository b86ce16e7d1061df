# How an episode ended, judged by the sim (automatic) or by a person (operator).

uint8 OUTCOME_NONE=0
# Task completed: both balls in the mug.
uint8 OUTCOME_SUCCESS=1
# A ball left the thermos and did not land in the mug.
uint8 OUTCOME_SPILL=2
# The arm or thermos touched the table or the mug.
uint8 OUTCOME_COLLISION=3
# The step limit was reached without success.
uint8 OUTCOME_TIMEOUT=4
# Any other failure judged by the operator.
uint8 OUTCOME_FAILURE=5
# The episode was cut short (a node died, an e-stop, a reset before the end).
uint8 OUTCOME_ABORTED=6

# stamp: time of the judgment; frame_id unused.
std_msgs/Header header
# Episode judged.
uint32 episode
# One of the OUTCOME_* values above.
uint8 outcome
# Who judged: "sim", "operator" or another node name.
string source
# Free text from the judge (e.g. which ball spilled, or the operator's remark).
string note
# Steps the episode lasted.
uint32 steps
