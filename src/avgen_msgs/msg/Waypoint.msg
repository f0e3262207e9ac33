# A waypoint chosen by an AV-WaN / AV-GeN policy: one cell of the 9 x 9 grid of candidate
# positions centred on the agent, spaced by the navigation-grid step. The centre cell means STOP.
#
# Grid indexing (row-major, index = row * 9 + col, 0..80):
#   row = 4 - offset_forward, col = 4 - offset_left   (row 0 is farthest ahead, col 0 farthest left)
# so index 40 (row 4, col 4) is the agent's own cell = STOP.

uint8 GRID_SIZE = 9
uint8 STOP_INDEX = 40

std_msgs/Header header  # stamp: the stamp of the observation the decision used;
                        # frame_id: the frame of `target`, normally "odom" (REP-105)
uint32 request_id       # DecisionRequest.request_id this waypoint answers (0 if unsolicited)
uint8 index             # cell of the 9 x 9 grid, 0..80 (see above)
int8 offset_forward     # cells ahead of the agent (+x of base_link at decision time), -4..4
int8 offset_left        # cells to the agent's left (+y of base_link at decision time), -4..4
float32 spacing         # metres between grid cells (the navigation-grid step), e.g. 1.0
geometry_msgs/Point target  # the waypoint's position in header.frame_id [m]; z = 0
bool stop               # true for the centre cell: the agent stops where it is
