# A low-level navigation action with SoundSpaces / Habitat semantics: the agent lives on a
# navigation graph with a fixed grid step (1.0 m by default) and four headings.

uint8 STOP = 0          # end the episode here (success if the agent is at the goal)
uint8 MOVE_FORWARD = 1  # move one grid step forward; into an obstacle: stay in place (collision)
uint8 TURN_LEFT = 2     # rotate +90 deg in place (counter-clockwise seen from above, REP-103)
uint8 TURN_RIGHT = 3    # rotate -90 deg in place

std_msgs/Header header  # stamp: the stamp of the observation this action answers (sim time of
                        # step k); frame_id: "base_link"
uint8 action            # one of the constants above
