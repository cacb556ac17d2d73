# What only the simulator knows, once per control period [step * Ts, (step + 1) * Ts).
std_msgs/Header header
uint64 step                          # the control period these values cover
float64 substep_period_s             # integration step of the plant (Ts / 100 = 10 us)
float64 current_a                    # motor current applied over the period (ZOH) [A]
float64[] friction_torque_nm         # true rolling friction at each substep [Nm]; divide by K_T for [A];
                                     # empty when the plant was asked not to fill it (parameter
                                     # diagnostics_friction_substeps, StartEpisode friction_substeps)
float64 position_m                   # true (unquantized) position at the end of the period [m]
float64 velocity_mps                 # true velocity at the end of the period [m/s]
float64 torque_constant_nm_per_a     # K_T of the simulated plant, to express friction as current
uint64 missed_deadlines              # real-time mode: periods that ran on a held (stale) command
