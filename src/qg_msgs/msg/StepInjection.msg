# The injected step of Section IV for one reversal direction.
int8 TO_POSITIVE = 1                 # reversal from negative to positive velocity
int8 TO_NEGATIVE = -1                # reversal from positive to negative velocity (the paper's t = 0.5 s)
int8 reversal_direction              # TO_POSITIVE or TO_NEGATIVE
float64 tau_s                        # step time after the reversal tau_s [s], on the Ts grid
float64 g_s_a                        # step size g_s [A]; the current applied is -reversal_direction * g_s_a
bool relaxed                         # true when objective (5) was relaxed to find a solution
string method                        # how it was obtained: e.g. "eq. (10)-(12)", "relaxed: cutoff 0.04 s", "manual"
float64 predicted_error_min_m        # min of the predicted e_p of eq. (4) [m]
float64 predicted_error_max_m        # max of the predicted e_p of eq. (4) [m]
