# The end of an episode on one node (qg_msgs/srv/StartEpisode), published once every reliable
# subscriber acknowledged what the node published in it (a recorder then holds the whole
# episode). Latched (transient local, depth 1 per node): ros2 topic echo /episode_status.
string node             # the node's full name (/plant, /controller)
uint32 episode          # the number the StartEpisode request gave
string name             # its name
uint64 steps            # plant: periods run; controller: samples answered
bool done               # true: the episode ended (false: it started)
float64 real_time_factor  # plant: simulated time per wall time over the episode (controller: 0)
int32 exit_code         # 0; or the code the node would have exited with (4: the following-error alarm latched)
string message          # one line: the node's summary of the episode
