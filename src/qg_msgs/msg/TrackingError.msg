# The controller's view of one control sample, published on /tracking_error.
# Sign convention: error_m = reference_m - position_m (e = r - x).
std_msgs/Header header
uint64 step                          # control step k, t = k * Ts
float64 reference_m                  # position reference r [m]
float64 position_m                   # measured (encoder) position x [m]
float64 error_m                      # tracking error e = r - x [m]
float64 current_feedforward_a        # multirate feedforward C_FF [A]
float64 current_feedback_a           # PID feedback C_FB [A]
float64 current_friction_compensation_a   # rolling-friction compensation, table read with r [A]
float64 current_step_injection_a     # the injected step of Section IV [A]
float64 current_total_a              # commanded total, after the limit [A]
bool current_limited                 # true when the current limit clipped the total
float64 time_since_reversal_s        # tau: time since the last reversal of the reference [s]
int8 reversal_direction              # velocity sign after that reversal: +1, -1 (0: none yet)
string mode                          # none | conventional | proposed; stopped once the following-error alarm latched (0 A)
