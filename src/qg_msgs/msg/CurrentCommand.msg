# Motor-current command held by the drive (ZOH) over [step * Ts, (step + 1) * Ts).
std_msgs/Header header
uint64 step                 # the encoder sample this command answers
float64 current_a           # total commanded motor current i [A], after the current limit
