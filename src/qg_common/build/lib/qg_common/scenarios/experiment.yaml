# A stand-in for the paper's experiment (Section V-B): the controller, the tuner and the
# friction table are those of the simulation with the n = 2 curve (paper_n2.yaml's
# nominal_model, friction_model and table: the design model identified on the stage), but the
# simulated stage differs from them the way a real one does.
# Section V-B: the step tuned on the real stage is 1.73 A at 5 ms (0.1379 A at 9 ms in the
# simulation), and the procedure of Fig. 8 had to be relaxed (e_c after 40 ms ignored) to find
# a solution at all. Chosen so that here, too:
#   * the conventional compensation shows a clear inverse response (about 6.7 um, 20 times the
#     0.34 um of paper_n2.yaml, the plant equal to its model);
#   * eqs. (10)-(12) without relaxation find no solution (qg_tuner.tuning, relaxation 'none');
#   * the paper's relaxation (ignore e_c after a cut-off, 'cutoff') finds one, a step of about
#     2.1 A at 8 ms, which removes most of the inverse response without a larger glitch.
# Measured numbers: tests/unit/test_plant_variants.py (test_experiment_scenario_*).
# The simulated-plant keys are documented in qg_plant_sim/plant_variants.py; units are in the key
# names: _m metres, _s seconds, _a amperes, _nm newton-metres, _kgm2, _nm_per_rad, _nms_per_rad.
name: paper_experiment_stand_in
description: >-
  Two-inertia ball-screw stage with the friction split between table and motor side, a rolling
  friction 18 % below the controller's table with a steeper pre-rolling curve and a direction-
  dependent part, a first-order current loop and a noisy linear encoder; the controller and the
  tuner keep the rigid model of eq. (1) and the friction table of paper_n2 (n = 2).

sample_period_s: 1.0e-3

nominal_model:                     # P_n of eq. (1): unchanged, the controller's design model
  lead_m_per_rad: 1.91e-3
  torque_constant_nm_per_a: 0.715
  inertia_kgm2: 0.015
  viscosity_nms_per_rad: 0.1

friction_model:                    # the controller's friction table (identified earlier): paper_n2's
  coulomb_torque_nm: 3.4
  pre_rolling_displacement_m: 10.0e-6
  shape_exponent: 2.0

plant:
  # The total inertia and viscosity are those of P_n (the paper identified them from the
  # frequency response, Fig. 3(b)); inertia_kgm2 = J_m + J_t and viscosity_nms_per_rad are
  # therefore left out (D = 0.1 N m s/rad is split D_m / D_t in proportion to the inertias).
  two_inertia:
    # Table side: a 100 kg table (carrying the y axis) at the motor shaft, J_t = M R^2.
    table_inertia_kgm2: 3.6481e-4            # 100 kg x (1.91e-3 m/rad)^2
    motor_inertia_kgm2: 1.463519e-2          # rotor + coupling + screw: J_n - J_t
    # Axial stiffness of screw + nut + support bearings 800 N/um, k = k_ax R^2:
    # anti-resonance f_ar = sqrt(k / J_t) / 2 pi = 450 Hz, resonance f_r = 456 Hz, far enough
    # above the 25 Hz loop that the rigid model fits the frequency response (as in the paper),
    # close enough that the screw's wind-up under the friction (lost motion 2 x 0.7 x Tc R / k
    # = 2.6 um) changes the shape of e_c. Softer screws (f_ar <= 300 Hz) defeat the cut-off
    # relaxation altogether (scripts/sweep.py around paper_n2).
    stiffness_nm_per_rad: 2918.48            # 800e6 N/m x (1.91e-3 m/rad)^2
    damping_nms_per_rad: 0.1019              # damping ratio 0.05 of the relative mode: 2 zeta sqrt(k J_m J_t / (J_m + J_t))
    # Where the friction acts: the balls of the ball-screw nut and of the linear-guide blocks
    # roll against the table's motion, so 70 % acts on the table (evaluated on x_t); the
    # preloaded support bearings of the screw turn with the motor, so 30 % acts on the motor
    # side (evaluated on R theta_m).
    motor_side_friction_fraction: 0.3
  friction:
    # Rolling friction 18 % below the table the controller was given (mean 2.8 N m vs 3.4 N m:
    # the preload and the grease of a warmed-up, run-in stage). This over-compensation after
    # every reversal is what makes the inverse response large and the tuned step big (the
    # paper's 1.73 A is about 2 x 0.6 N m / K_T). A direction-dependent part +-0.1 N m (the
    # pull of a cable carrier): the Masing branch from +Tc_pos = 2.9 to -Tc_neg = 2.7 spans
    # 5.6 N m over the pre-rolling width; being a constant load, it is rejected by the integrator.
    coulomb_torque_positive_nm: 2.9
    coulomb_torque_negative_nm: 2.7
    # The real pre-rolling curve rises faster than the table's fitted n = 2 (initial slope
    # n (Tc_pos + Tc_neg) / d_pr), over the same 10 um (pre_rolling_displacement_m as in
    # friction_model).
    shape_exponent: 2.5
  # Current loop of about 800 Hz bandwidth: tau_i = 0.2 ms (the paper assumes it infinitely
  # fast, Section II); it delays and smooths the ZOH staircase of the compensation.
  current_loop_time_constant_s: 2.0e-4
  # Interpolation noise of a 1 nm/pulse linear encoder, 1.5 nm RMS, before the 1 nm rounding;
  # it keeps e_c from decaying to zero, which alone already defeats (10) on the tail.
  encoder_noise_std_m: 1.5e-9
  encoder_noise_seed: 7
  substeps_per_sample: 100
  encoder_resolution_m: 1.0e-9
  initial_position_m: 0.0
  initial_friction_direction: -1

controller:                        # as in paper_n2.yaml
  closed_loop_bandwidth_hz: 25.0
  current_limit_a: 20.0
  friction_table_resolution_m: 1.0e-7
  friction_table_file: friction_tables/paper_n2.csv   # paper_n2's table (friction_model)

reference:
  amplitude_m: 5.0e-3
  frequency_hz: 1.0
  cycles: 2
