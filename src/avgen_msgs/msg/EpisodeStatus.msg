# Progress and result of a navigation episode, for evaluation and for humans.
# Never an input of the policy: it contains privileged information (distance to the goal).

uint8 STATE_RUNNING = 0
uint8 STATE_SUCCEEDED = 1   # STOP at the goal
uint8 STATE_FAILED = 2      # STOP elsewhere, step limit reached, or aborted (see reason)

std_msgs/Header header      # stamp: sim time of the current step; frame_id: "map"
string episode_id           # e.g. "test_unheard/17" or "random/seed=3"
string scene_id             # scene the episode takes place in
string sound_id             # source sound id (the agent never sees it)
uint8 state                 # one of the STATE_* constants
string reason               # why the episode ended: "", "success", "wrong_stop", "max_steps",
                            # "aborted: ..."
uint32 step                 # low-level actions taken so far
uint32 max_steps            # step limit of the episode (500 as SoundSpaces)
uint32 collisions           # MOVE_FORWARD actions that hit an obstacle
float32 distance_to_goal    # geodesic distance from the agent to the goal [m]
float32 geodesic_start      # geodesic distance from the start to the goal [m]
uint32 oracle_actions       # actions of the shortest action sequence to the goal, STOP included
float32 path_length         # distance travelled so far [m]
float32 success             # 1.0 on success, else 0.0 (valid when state != RUNNING)
float32 spl                 # success weighted by path length, 0..1 (valid when done)
float32 soft_spl            # soft SPL, 0..1 (valid when done)
float32 sna                 # success weighted by number of actions, 0..1 (valid when done)
uint8[] actions             # low-level actions applied so far (0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT,
                            # 3 TURN_RIGHT): replays the episode exactly
