# The planner asks the policy for a new waypoint: at the start of an episode, when the last
# waypoint was reached, after the maximum number of actions per waypoint, when the waypoint
# became unreachable on the current map, or again after a timeout (same request_id, RETRY).

uint8 REASON_EPISODE_START = 0
uint8 REASON_WAYPOINT_REACHED = 1
uint8 REASON_MAX_ACTIONS = 2
uint8 REASON_UNREACHABLE = 3
uint8 REASON_RETRY = 4

std_msgs/Header header      # stamp: the stamp of the observation the decision must use
                            # (sim time of step k); frame_id: "odom"
uint32 request_id           # increases with every new request; a RETRY repeats the id
uint8 reason                # one of the REASON_* constants
bool[81] navigable          # navigability of the 9 x 9 waypoint grid on the current occupancy
                            # map, row-major with the indexing of Waypoint.msg; the policy masks
                            # the cells that are false (the centre, STOP, is always true)
