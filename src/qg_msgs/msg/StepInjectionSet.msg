# The step-injection parameters for every reversal direction, as one message.
# Published transient-local by the tuner so that a controller started later gets the last one.
std_msgs/Header header
StepInjection[] injections           # at most one entry per reversal direction
string source                        # where they come from: a bag path, a parameter file, "manual"
