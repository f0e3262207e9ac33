# A node's liveness signal (as Nav2's bond): every AV-GeN node publishes one every
# `heartbeat_period` seconds on /avgen/heartbeat from its executor. The lifecycle manager
# restarts an active node whose heartbeats stop (its executor is stuck or the process is gone).

std_msgs/Header header      # stamp: the node's wall clock (not sim time)
string node                 # fully qualified node name, e.g. "/sim_node"
uint8 state                 # lifecycle_msgs/State id: 1 unconfigured, 2 inactive, 3 active, 4 finalized
uint32 sequence             # counts up from 0 in each process (a restart starts again at 0)
string message              # why the node's last transition failed ("" when it did not)
