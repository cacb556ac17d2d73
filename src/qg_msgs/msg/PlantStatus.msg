# The plant's state once a second, for a person watching (ros2 topic echo /plant/status).
std_msgs/Header header               # stamped with the simulated time of the plant's step
string mode                          # lockstep | realtime
uint64 step                          # the step the plant is at
float64 sim_time_s                   # its simulated time, step * Ts [s]
float64 target_real_time_factor      # lockstep: 0 as fast as possible, 1.0 paced to the wall clock; realtime 1
float64 real_time_factor             # achieved over the last report: simulated s per wall s
float64 real_time_factor_run         # achieved since the start
uint64 missed_deadlines              # realtime: periods that ran on a held (stale) command
uint64 command_timeouts              # faults: times no command came for command_timeout_s
uint64 dropped_commands              # commands dropped (late, future, non-finite, ...)
bool commanding                      # false while the plant holds 0 A after a command timeout
