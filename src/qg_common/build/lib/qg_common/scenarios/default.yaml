# The paper's simulation (Sections III and V-A): no modelling error. The pre-rolling curve,
# which the paper shows only as measured data (Fig. 3(c)), is calibrated so that the paper's
# procedure reproduces Section V-A: the tuner's defaults (eq. (10) over the inverse lobe) on the
# conventional run give tau_s = 9 ms, g_s = 0.1367 A at the 0.5 s reversal (the paper: 9 ms,
# 0.1379 A). Search: scripts/calibrate_friction.py, a grid over (d_pr, n) of
# T = -Tc + 2 Tc (1 - (1 - d/d_pr)^n); d_pr is the paper's 10 um, n = 7.5. Checked by
# tests/unit/test_fidelity.py. The earlier default, n = 2 (12 ms, 0.1481 A), is paper_n2.yaml.
# Every node and the tuner read this one file; no constant is typed twice.
# Units are in the key names: _m metres, _s seconds, _a amperes, _nm newton-metres.
name: paper_simulation
description: >-
  Rigid ball-screw stage of eq. (1) with the paper's nominal values; the plant's
  rolling friction equals the controller's friction model (no modelling error); the
  pre-rolling curve calibrated to the paper's tuned step (Section V-A).

sample_period_s: 1.0e-3            # Ts, control and encoder period

nominal_model:                     # P_n of eq. (1): the design model of controller and tuner
  lead_m_per_rad: 1.91e-3          # R, rotation-to-translation ratio
  torque_constant_nm_per_a: 0.715  # K_T
  inertia_kgm2: 0.015              # J_n
  viscosity_nms_per_rad: 0.1       # D_n

friction_model:                    # rolling friction of Fig. 2 / Fig. 3(c)
  coulomb_torque_nm: 3.4           # Tc, rolling region
  pre_rolling_displacement_m: 10.0e-6   # width of the pre-rolling region after a reversal
  shape_exponent: 7.5              # branch T = -Tc + 2 Tc (1 - (1 - d/d_pr)^n), 0 <= d <= d_pr:
                                   # calibrated (see the head of this file)

plant:                             # the simulated stage; what is not given here equals the nominal model
  substeps_per_sample: 100         # integration at Ts/100 = 10 us
  encoder_resolution_m: 1.0e-9     # linear encoder, 1 nm/pulse
  initial_position_m: 0.0
  initial_friction_direction: -1   # at rest in the rolling region, last moved in -x (as after homing)

controller:
  closed_loop_bandwidth_hz: 25.0   # quadruple closed-loop pole at -wc, wc = 2 pi 25 rad/s
  current_limit_a: 20.0            # limit on the total commanded current (a peak drive current)
  friction_table_resolution_m: 1.0e-7   # 0.1 um over 0..10 um (Fig. 5)
  friction_table_file: friction_tables/paper_simulation.csv   # the table of friction_model (no modelling
                                   # error), written by: ros2 run qg_plant_sim write_friction_table

reference:                         # r = A (1 - cos 2 pi f t)
  amplitude_m: 5.0e-3
  frequency_hz: 1.0
  cycles: 2
