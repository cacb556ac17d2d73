# One sample of the linear encoder, published by the stage at every control period Ts.
# header.stamp is the simulated time of the sample, t = step * Ts.
std_msgs/Header header
uint64 step                 # control step k; the controller answers with a CurrentCommand of the same step
int64 position_counts       # encoder counts, position_m = position_counts * resolution_m
float64 position_m          # quantized table position x [m]
float64 resolution_m        # encoder resolution [m/count] (1 nm in the paper)
