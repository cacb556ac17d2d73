# X axis of the circular test: the paper's stage, no modelling error, with the n = 2
# pre-rolling curve of paper_n2.yaml and its table (the curve family of circle_y.yaml; the
# default scenario's n = 7.5 is calibrated to the paper's one reversal of Section V-A).
# The Y axis is circle_y.yaml; scripts/circle_test.py runs both together.
# Every node and the tuner read this one file; no constant is typed twice.
# Units are in the key names: _m metres, _s seconds, _a amperes, _nm newton-metres.
name: circle_x
description: >-
  X axis of a circular test: the paper's stage (eq. (1), nominal values, friction of
  Fig. 3(c) with the pre-rolling curve n = 2) on one axis of a circle; no modelling error.

sample_period_s: 1.0e-3            # Ts, control and encoder period

nominal_model:                     # P_n of eq. (1): the design model of controller and tuner
  lead_m_per_rad: 1.91e-3          # R, rotation-to-translation ratio
  torque_constant_nm_per_a: 0.715  # K_T
  inertia_kgm2: 0.015              # J_n
  viscosity_nms_per_rad: 0.1       # D_n

friction_model:                    # rolling friction of Fig. 2 / Fig. 3(c)
  coulomb_torque_nm: 3.4           # Tc, rolling region
  pre_rolling_displacement_m: 10.0e-6   # width of the pre-rolling region after a reversal
  shape_exponent: 2.0              # branch T = -Tc + 2 Tc (1 - (1 - d/d_pr)^n), 0 <= d <= d_pr

plant:                             # the simulated stage; what is not given here equals the nominal model
  substeps_per_sample: 100         # integration at Ts/100 = 10 us
  encoder_resolution_m: 1.0e-9     # linear encoder, 1 nm/pulse
  initial_position_m: 0.0
  initial_friction_direction: -1   # at rest in the rolling region, last moved in -x (as after homing)

controller:
  closed_loop_bandwidth_hz: 25.0   # quadruple closed-loop pole at -wc, wc = 2 pi 25 rad/s
  current_limit_a: 20.0            # limit on the total commanded current (a peak drive current)
  friction_table_resolution_m: 1.0e-7   # 0.1 um over 0..10 um (Fig. 5)
  friction_table_file: friction_tables/paper_n2.csv   # paper_n2's table, = friction_model (no
                                   # modelling error)

reference:                         # one axis of an ISO 230-4 circular test (qg_controller.reference)
  shape: circle
  axis: x                          # this file's axis; the other axis is its own scenario file
  radius_m: 25.0e-3                # R; the path runs about its centre, starting at rest on the
                                   # diagonal (315 deg ccw, 135 deg cw) where both axes leave in +
  feed_m_per_min: 3.0              # F: v = 50 mm/s, reversal acceleration v^2 / R = 0.1 m/s^2
  direction: ccw                   # ccw | cw
  turns: 2                         # whole turns, lead-in and lead-out included (back at the start)
  lead_in_s: 0.2                   # raised-cosine ramp of the angular speed from rest; its arc
  lead_out_s: 0.2                  # (omega T / 2) must stay below 45 deg
