"""The MuJoCo stage (qg_mujoco.stage): MuJoCo's friction as the paper's stage model says, the
stage's trajectory as MuJoCo's own mj_step loop, the units of a slide and a hinge, the errors."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from qg_mujoco.node import paper_stage_file
from qg_mujoco.stage import MujocoStage, MujocoStageError

KT, R, TS = 0.715, 1.91e-3, 1e-3
PAPER = str(paper_stage_file())


def paper_stage(**kw) -> MujocoStage:
    return MujocoStage(PAPER, torque_constant_nm_per_a=KT,
                       lead_m_per_rad=R, sample_period_s=TS, encoder_resolution_m=1e-9, **kw)


def model_values(stage: MujocoStage):
    """J, D [per the joint], T_c and the bristle's k of the paper's model, read from MuJoCo."""
    m = stage.model
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, 'stage')
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, 'bristle')
    return (float(m.dof_armature[m.jnt_dofadr[j]]), float(m.dof_damping[m.jnt_dofadr[j]]),
            float(m.tendon_frictionloss[0]), float(m.jnt_stiffness[b]))


def run_torque(stage: MujocoStage, torque_nm, steps: int, ramp_steps: int = 0) -> np.ndarray:
    """Positions [m] after each period under a motor torque [Nm] (ramped over ``ramp_steps``)."""
    xs = []
    for k in range(steps):
        scale = min(1.0, (k + 1) / ramp_steps) if ramp_steps else 1.0
        stage.step(torque_nm * scale / KT)
        xs.append(stage.position_m)
    return np.array(xs)


@pytest.mark.parametrize('fraction', [0.3, 0.7, 0.97])
def test_a_torque_below_tc_holds_the_stage_in_its_pre_rolling(fraction):
    """Ramped to fraction x T_c (no step: a step's overshoot would be a dynamic load), held
    1 s: the stage sits at the bristle's deflection T / k (x = R T / k, within 1 %), inside the
    pre-rolling region (<= 10 um / 2 from the start), and creeps by at most 20 nm in that second
    (MuJoCo's soft friction: the bound of models/paper_stage.xml's comment)."""
    stage = paper_stage(friction_substeps=False)
    _, _, tc, k = model_values(stage)
    torque = fraction * tc
    xs = run_torque(stage, torque, 1500, ramp_steps=300)
    held = xs[499:]
    assert held[0] == pytest.approx(R * torque / k, rel=0.01)
    assert np.abs(xs).max() <= 5e-6
    assert abs(held[-1] - held[0]) <= 20e-9


@pytest.mark.parametrize('torque_nm', [5.0, 8.0, -6.0])
def test_above_tc_the_stage_accelerates_by_the_torque_over_tc(torque_nm):
    """Past the pre-rolling (from 50 ms), the acceleration from the trajectory's second
    differences is (T - sign T T_c - D v) / J within 0.5 %, J, D, T_c the model's."""
    stage = paper_stage(friction_substeps=False)
    j, d, tc, _ = model_values(stage)
    xs = run_torque(stage, torque_nm, 300) / R          # the motor's angle [rad]
    v = np.diff(xs) / TS                                # at the midpoints
    a = np.diff(v) / TS                                 # at the samples 1 .. n-2
    for k in range(50, 298, 40):
        expected = (torque_nm - np.sign(torque_nm) * tc - d * 0.5 * (v[k - 1] + v[k])) / j
        assert a[k - 1] == pytest.approx(expected, rel=0.005)


def own_loop(model_file: str, joint: str, currents, gear: float, effort_per_amp: float):
    """MuJoCo's own loop on the same commands: ctrl = effort / gear, held Ts / timestep steps."""
    m = mujoco.MjModel.from_xml_path(model_file)
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)
    n = round(TS / m.opt.timestep)
    q = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)]
    out = []
    for i in currents:
        d.ctrl[0] = i * effort_per_amp / gear
        for _ in range(n):
            mujoco.mj_step(m, d)
        out.append(float(d.qpos[q]))
    return np.array(out)


@pytest.mark.parametrize('substeps', [True, False])
def test_the_stage_steps_as_mujocos_own_loop(substeps):
    """Random currents: the stage's positions equal MuJoCo's own mj_step loop exactly (one
    mj_step per substep there; nstep at once, or step by step, in the stage)."""
    currents = np.random.default_rng(7).uniform(-8.0, 8.0, 400)
    stage = paper_stage(friction_substeps=substeps)
    got = []
    for i in currents:
        stage.step(i)
        got.append(stage.position_m)
    assert np.array_equal(np.array(got), own_loop(PAPER, 'stage', currents, 1.0, KT) * R)


def slide_model(tmp_path: Path, mass=2.5, gear=4.0, friction=30.0, name='carriage') -> str:
    path = tmp_path / 'slide.xml'
    path.write_text(f"""<mujoco><option timestep="2e-5"/><worldbody><body>
      <joint name="{name}" type="slide" axis="1 0 0" frictionloss="{friction}"
             solreffriction="4e-5 1" solimpfriction="0.9999 0.9999 0.001"/>
      <inertial pos="0 0 0" mass="{mass}" diaginertia="1 1 1"/></body></worldbody>
      <actuator><motor joint="{name}" gear="{gear}"/></actuator></mujoco>""")
    return str(path)


def test_a_slide_is_the_axis_in_metres_and_the_current_its_force(tmp_path):
    """One slide, one actuator, no names: F = K_T i / R whatever the gear; past the friction
    the carriage accelerates by (F - F_c) / m (within 0.5 %); the trajectory is MuJoCo's own
    loop's; the encoder is the position quantised."""
    path = slide_model(tmp_path)
    stage = MujocoStage(path, torque_constant_nm_per_a=KT, lead_m_per_rad=R, sample_period_s=TS,
                        encoder_resolution_m=1e-9)
    assert (stage.axis.joint, stage.axis.joint_type, stage.substeps_per_sample) == ('carriage',
                                                                                      'slide', 50)
    current = 0.5
    xs = []
    for _ in range(200):
        stage.step(current)
        xs.append(stage.position_m)
        assert stage.encoder_counts == round(stage.position_m / 1e-9)
    a = np.diff(xs, 2) / TS ** 2
    assert a[100:].mean() == pytest.approx((KT * current / R - 30.0) / 2.5, rel=0.005)
    assert np.array_equal(np.array(xs), own_loop(path, 'carriage', [current] * 200, 4.0, KT / R))
    assert stage.friction_torque_nm == pytest.approx(30.0 * R)     # sliding: F_c, as torque


def test_several_joints_and_one_actuator_the_actuators_joint_is_the_axis():
    """The paper's stage has its bristle's joint too: no name needed, its motor names it."""
    axis = paper_stage().axis
    assert (axis.joint, axis.joint_type, axis.actuator) == ('stage', 'hinge', 'motor')
    assert axis.metres_per_unit == R and axis.control_per_amp == KT


def test_reset_is_the_initial_state_again():
    stage = paper_stage(friction_substeps=False)
    first = run_torque(stage, 6.0, 50)
    stage.reset()
    assert stage.step_index == 0 and stage.position_m == 0.0
    assert np.array_equal(run_torque(stage, 6.0, 50), first)


def write(tmp_path: Path, body: str, name='m.xml') -> str:
    path = tmp_path / name
    path.write_text(f'<mujoco>{body}</mujoco>')
    return str(path)


TWO = ('<worldbody><body><joint name="a" type="slide"/><geom size="0.1"/><body>'
       '<joint name="b" type="slide"/><geom size="0.1"/></body></body></worldbody>')


@pytest.mark.parametrize('body, names, wanted', [
    (None, {}, 'no such file'),
    ('<worldbody><body><joint type="slide"</worldbody>', {}, 'model_file'),
    (TWO + '<tendon><fixed name="t"><joint joint="a" coef="1"/></fixed></tendon>'
           '<actuator><motor tendon="t"/></actuator>', {}, 'has 2 joints (a, b): name'),
    (TWO + '<actuator><motor joint="a"/></actuator>', {'joint': 'c'}, "no joint named 'c'"),
    (TWO + '<actuator><motor joint="a"/><motor joint="b"/></actuator>', {'joint': 'a'},
     'has 2 actuators'),
    (TWO + '<actuator><motor joint="a"/></actuator>', {'joint': 'b'}, 'does not drive joint'),
    (TWO, {'joint': 'a'}, 'no actuator'),
    ('<worldbody><body><joint type="ball"/><geom size="0.1"/></body></worldbody>'
     '<actuator><motor joint="0" gear="1 0 0"/></actuator>', {}, 'ball joint'),
    ('<worldbody><body><joint name="a" type="slide"/><geom size="0.1"/></body></worldbody>'
     '<actuator><position joint="a" kp="10"/></actuator>', {}, 'not a force actuator'),
    ('<option timestep="3e-4"/><worldbody><body><joint name="a" type="slide"/>'
     '<geom size="0.1"/></body></worldbody><actuator><motor joint="a"/></actuator>', {},
     'does not divide'),
])
def test_a_model_that_cannot_be_a_stage_is_one_line(tmp_path, body, names, wanted):
    path = str(tmp_path / 'missing.xml') if body is None else write(tmp_path, body)
    if body is not None and 'type="ball"' in body:
        path = write(tmp_path, body.replace('joint="0"', 'joint="j"').replace(
            '<joint type="ball"/>', '<joint name="j" type="ball"/>'))
    with pytest.raises(MujocoStageError) as err:
        MujocoStage(path, torque_constant_nm_per_a=KT, lead_m_per_rad=R, sample_period_s=TS,
                    encoder_resolution_m=1e-9, **names)
    assert wanted in str(err.value) and '\n' not in str(err.value)


def test_a_model_that_blows_up_is_an_error_at_its_period(tmp_path):
    """A spring far stiffer than the timestep resolves (explicit Euler): MuJoCo's warning of a
    bad acceleration, or a non-finite state, is a MujocoStageError naming the step."""
    path = write(tmp_path, '<option timestep="1e-3" integrator="Euler"/><worldbody><body>'
                 '<joint name="a" type="slide" stiffness="1e9"/><geom size="0.1" mass="0.001"/>'
                 '</body></worldbody><actuator><motor joint="a"/></actuator>')
    stage = MujocoStage(path, torque_constant_nm_per_a=KT, lead_m_per_rad=R, sample_period_s=TS,
                        encoder_resolution_m=1e-9)
    with pytest.raises(MujocoStageError, match='blew up at step'):
        for _ in range(1000):
            stage.step(1.0)
