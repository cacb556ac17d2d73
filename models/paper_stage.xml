<!-- The paper's ball-screw stage (Isaoka & Terada, Table I) as a MuJoCo model, for qg_mujoco.

  The stage is its motor's angle theta [rad] (a hinge): x = R theta with the lead R = 1.91 mm/rad
  (the scenario's lead_m_per_rad; qg_mujoco converts). J theta'' + D theta' = K_T i - T_f:
    J   = 0.015 kg m^2   the joint's armature (its body's own inertia about the axis is ~0)
    D   = 0.1 Nms/rad    the joint's damping
    K_T = 0.715 Nm/A     not here: the node converts the current, control = K_T i / gear [Nm]
    T_c = 3.4 Nm         MuJoCo's frictionloss (dry friction as a constraint), see below
  Timestep 10 us = Ts / 100, as the paper integrates; the control is held over the 100 steps.

  The pre-rolling region: MuJoCo's frictionloss alone is velocity-level, a regularised dry
  friction: below T_c it does not hold a position, it lets the joint creep at a velocity set by
  solref/solimp (with the defaults, solref 0.02 s and solimp 0.9, this stage creeps 6.4 mm in
  1 s under 0.97 T_c, measured: no stick, no pre-rolling). So the model declares the
  pre-rolling element itself, a bristle in series with the frictionloss (a Dahl-like element,
  not qg_plant_sim's Maxwell-slip):
    stage --(spring k, damper c)-- bristle --(frictionloss T_c)-- ground
  * joint "bristle": a hinge on the stage's body, the bristle's deflection beta [rad] from the
    stage, stiffness k = 1300 Nm/rad: from -T_c to +T_c in 2 T_c / k = 5.2 mrad = 10 um of x
    (the paper's pre-rolling width). Its armature 1e-3 kg m^2 acts on beta only (armature is
    per degree of freedom, not a body's inertia): the stage's inertia stays J, while the
    tendon's inverse inertia (1/J + 1/1e-3) stays moderate, which keeps the creep small.
    Damping c = 1.6 Nms/rad: the bristle's own mode (180 Hz) damped, and the stage-on-spring
    mode (47 Hz) to about 0.18 of critical; both resolved by the 10 us step.
  * tendon "contact" = theta + beta, the bristle's angle from ground: the frictionloss T_c acts
    there, so the stage feels the spring k beta (bounded by T_c) while the bristle sticks, and
    T_c once it slides.
  The stick is held by the friction constraint's softness set stiff: solreffriction with the
  smallest time constant MuJoCo keeps (2 timesteps, 20 us) and solimpfriction's impedance at
  its maximum 0.9999: the creep velocity (1 - d) / d x a0 / b (a0 the bristle's unconstrained
  acceleration, b = 2 / (d x 20 us)) is a few nm/s of x: 6 nm over 1 s under 0.97 T_c,
  measured; tests/unit/test_mujoco_stage.py bounds it at 20 nm. The implicitfast integrator
  takes the damping implicitly (stable with the stiff bristle); the actuator's control is the
  joint torque [Nm] (gear 1; ctrlrange none: the controller's current limit bounds it).
-->
<mujoco model="paper_stage">
  <compiler angle="radian"/>
  <option timestep="1e-5" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="stage">
      <!-- The stage: the motor's angle (x = R theta); J as armature, D as damping. -->
      <joint name="stage" type="hinge" axis="0 0 1" armature="0.015" damping="0.1"/>
      <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      <body name="bristle">
        <!-- The pre-rolling element: the bristle's deflection from the stage. -->
        <joint name="bristle" type="hinge" axis="0 0 1" stiffness="1300" damping="1.6"
               armature="1e-3"/>
        <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>
      </body>
    </body>
  </worldbody>
  <tendon>
    <!-- The bristle's angle from ground, theta + beta: where the rolling friction acts. -->
    <fixed name="contact" frictionloss="3.4" solreffriction="2e-5 1"
           solimpfriction="0.9999 0.9999 0.001 0.5 2">
      <joint joint="stage" coef="1"/>
      <joint joint="bristle" coef="1"/>
    </fixed>
  </tendon>
  <actuator>
    <motor name="motor" joint="stage" gear="1"/>
  </actuator>
</mujoco>
