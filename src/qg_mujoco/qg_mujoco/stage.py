"""A stage of any MJCF file, stepped by MuJoCo, with the plant's stepping interface.

:class:`MujocoStage` has ``qg_plant_sim.stepping.StageStepper``'s outside (``step(current_a)``,
``step_index``, the encoder, the true state, ``last_period_friction_nm``), so the plant node's
loop (``qg_plant_sim.plant_loop``) runs it as it runs qg_plant_sim's stages. Nothing here
imports rclpy.

The stage's axis is one joint of the model, driven by one actuator:
* a model with one joint and one actuator needs no names; otherwise each is named, but for
  the joint of a model's only actuator (the file names it there);
* a slide joint is the axis in metres; a hinge joint is the motor's angle [rad], x = R theta
  with the lead R;
* the commanded current i gives the joint's effort K_T i [Nm] (hinge) or K_T i / R [N]
  (slide), and the actuator's control is that effort / (gear x gain): the actuator must be a
  plain force actuator on that joint (``motor``, or ``general`` with a fixed gain and no bias
  or activation dynamics), so that the control maps to the effort exactly.

One control period Ts is ``substeps`` = Ts / timestep MuJoCo steps at the model's own timestep
with the control held (ZOH): one ``mj_step(m, d, nstep)`` call, or, where the friction at each
substep is wanted (``friction_substeps``, the plant's diagnostics), one call per substep. The
stage's friction is the generalized force of the model's dry-friction constraints
(``frictionloss`` of joints and tendons) on the axis' degree of freedom, in the motor's torque
[Nm], with the sign of the project's T_f (it opposes the motion: J theta'' = K_T i - T_f - ...).
A model that blows up (a non-finite or huge acceleration, MuJoCo's own warnings) raises
:class:`MujocoStageError` at the period it happens.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional

import mujoco
import numpy as np

from qg_common.errors import QgError

__all__ = ['MujocoStageError', 'AxisMapping', 'MujocoStage', 'load_model', 'map_axis']

# MuJoCo's warnings that mean the simulation is no longer the model's (mjtWarning).
_BLOW_UP_WARNINGS = ('mjWARN_BADQACC', 'mjWARN_BADQVEL', 'mjWARN_BADQPOS', 'mjWARN_BADCTRL')
_FRICTION_ROWS = (int(mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF),
                  int(mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON))
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)
_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_JOINT_TYPES = {int(mujoco.mjtJoint.mjJNT_FREE): 'free', int(mujoco.mjtJoint.mjJNT_BALL): 'ball',
                _SLIDE: 'slide', _HINGE: 'hinge'}


# MuJoCo's last warning text: kept here (its error names it), not appended to a MUJOCO_LOG.TXT
# in the user's folder, MuJoCo's default.
_last_warning = ['']


def _keep_warning(text: str) -> None:
    _last_warning[0] = ' '.join(str(text).split())


class MujocoStageError(QgError, ValueError):
    """The MJCF file cannot be a stage (missing, invalid, ambiguous) or the model blew up."""


def load_model(model_file: str) -> mujoco.MjModel:
    """The compiled model of ``model_file``; MujocoStageError (one line) if it cannot be."""
    path = Path(model_file)
    if not path.is_file():
        raise MujocoStageError(f'model_file {model_file}: no such file')
    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:         # MuJoCo's XML and compile errors
        raise MujocoStageError(f'model_file {model_file}: {" ".join(str(exc).split())}') from None


@dataclass(frozen=True)
class AxisMapping:
    """Where the stage's axis is in a model: the joint, its degree of freedom and qpos address,
    the actuator, and the factors between the model's units and the stage's.

    metres_per_unit: x [m] per joint unit (slide 1; hinge the lead R [m/rad]);
    control_per_amp: the actuator's control per ampere of motor current;
    torque_per_effort_nm: motor torque [Nm] per unit of the joint's effort (slide R, hinge 1).
    """

    joint: str
    joint_type: str
    dof: int
    qpos: int
    actuator: str
    actuator_id: int
    metres_per_unit: float
    control_per_amp: float
    torque_per_effort_nm: float


def _names(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int) -> List[str]:
    return [mujoco.mj_id2name(model, kind, i) or f'#{i}' for i in range(count)]


def _pick(model: mujoco.MjModel, kind: mujoco.mjtObj, count: int, name: str, what: str,
          parameter: str) -> int:
    names = _names(model, kind, count)
    if name:
        index = mujoco.mj_name2id(model, kind, name)
        if index < 0:
            raise MujocoStageError(f'the model has no {what} named {name!r} (its {what}s: '
                                   f'{", ".join(names) or "none"})')
        return index
    if count == 1:
        return 0
    if count == 0:
        raise MujocoStageError(f'the model has no {what}: a stage needs one')
    raise MujocoStageError(f'the model has {count} {what}s ({", ".join(names)}): name the '
                           f'stage\'s one with the parameter {parameter}')


def map_axis(model: mujoco.MjModel, joint: str = '', actuator: str = '', *,
             torque_constant_nm_per_a: float, lead_m_per_rad: float) -> AxisMapping:
    """The stage's axis of ``model`` (module docstring), or MujocoStageError (one line).

    The actuator: ``actuator``, else the model's only one. The joint: ``joint``, else the
    model's only one, else the joint that actuator drives (the file names it there)."""
    a = _pick(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu, actuator, 'actuator', 'actuator')
    drives_joint = int(model.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
    if not joint and model.njnt > 1 and drives_joint:
        j = int(model.actuator_trnid[a, 0])
    else:
        j = _pick(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt, joint, 'joint', 'joint')
    joint_name = _names(model, mujoco.mjtObj.mjOBJ_JOINT, model.njnt)[j]
    actuator_name = _names(model, mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu)[a]
    kind = int(model.jnt_type[j])
    if kind not in (_SLIDE, _HINGE):
        raise MujocoStageError(f'joint {joint_name!r} is a {_JOINT_TYPES.get(kind, kind)} joint: '
                               'a stage\'s axis is a slide (m) or a hinge (the motor\'s angle, rad)')
    if not drives_joint or int(model.actuator_trnid[a, 0]) != j:
        raise MujocoStageError(f'actuator {actuator_name!r} does not drive joint {joint_name!r} '
                               '(a stage\'s actuator acts on its joint directly)')
    plain = (int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
             and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE)
             and int(model.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_NONE))
    gear = float(model.actuator_gear[a, 0])
    gain = float(model.actuator_gainprm[a, 0])
    if not plain or gear * gain == 0.0:
        raise MujocoStageError(f'actuator {actuator_name!r} is not a force actuator (a motor: '
                               'fixed gain, no bias, no activation, nonzero gear): its control '
                               'cannot be the motor current\'s effort')
    slide = kind == _SLIDE
    effort_per_amp = torque_constant_nm_per_a / (lead_m_per_rad if slide else 1.0)
    return AxisMapping(joint=joint_name, joint_type=_JOINT_TYPES[kind],
                       dof=int(model.jnt_dofadr[j]), qpos=int(model.jnt_qposadr[j]),
                       actuator=actuator_name, actuator_id=a,
                       metres_per_unit=1.0 if slide else lead_m_per_rad,
                       control_per_amp=effort_per_amp / (gear * gain),
                       torque_per_effort_nm=lead_m_per_rad if slide else 1.0)


def substeps_per_period(model: mujoco.MjModel, sample_period_s: float) -> int:
    """Ts / timestep as an integer, or MujocoStageError: the control is held a whole number of
    MuJoCo steps."""
    timestep = float(model.opt.timestep)
    ratio = sample_period_s / timestep
    n = round(ratio)
    if n < 1 or abs(ratio - n) > 1e-6 * n:
        raise MujocoStageError(f'the model\'s timestep {timestep:g} s does not divide the '
                               f'control period {sample_period_s:g} s')
    return int(n)


class MujocoStage:
    """One axis of a MuJoCo model stepped once per control period (module docstring).

    Units: position [m], velocity [m/s], current [A], torque [N m], time [s]. The stage starts
    at the model's initial state (``mj_resetData``: qpos0, at rest) with the axis' joint moved
    to ``initial_position_m``; the encoder reads the axis' position quantised to
    ``encoder_resolution_m``.
    """

    def __init__(self, model_file: str, *, torque_constant_nm_per_a: float,
                 lead_m_per_rad: float, sample_period_s: float, encoder_resolution_m: float,
                 joint: str = '', actuator: str = '', initial_position_m: float = 0.0,
                 friction_substeps: bool = True, model: Optional[mujoco.MjModel] = None) -> None:
        """``model``: the compiled ``model_file`` when the caller has it (not loaded again)."""
        if not encoder_resolution_m > 0.0:
            raise MujocoStageError(f'encoder_resolution_m must be > 0, got {encoder_resolution_m!r}')
        mujoco.set_mju_user_warning(_keep_warning)
        self.model_file = str(model_file)
        self.model = model if model is not None else load_model(model_file)
        self.axis = map_axis(self.model, joint, actuator,
                             torque_constant_nm_per_a=torque_constant_nm_per_a,
                             lead_m_per_rad=lead_m_per_rad)
        self.sample_period_s = float(sample_period_s)
        self.substeps_per_sample = substeps_per_period(self.model, self.sample_period_s)
        self.encoder_resolution_m = float(encoder_resolution_m)
        self.friction_substeps = bool(friction_substeps)
        self.initial_position_m = float(initial_position_m)
        self.data = mujoco.MjData(self.model)
        # MuJoCo's rows of dry friction, one per dof and tendon with a frictionloss.
        self._friction_rows = int(np.count_nonzero(self.model.dof_frictionloss > 0)
                                  + np.count_nonzero(self.model.tendon_frictionloss > 0))
        self._friction_buf = array('d', [0.0]) * self.substeps_per_sample
        self._step_index = 0
        self.reset()

    def reset(self) -> None:
        """The model's initial state again (``mj_resetData``), the axis at the initial
        position, step 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self.axis.qpos] = self.initial_position_m / self.axis.metres_per_unit
        mujoco.mj_forward(m, d)
        self._step_index = 0
        friction = self._friction_now()
        for k in range(self.substeps_per_sample):
            self._friction_buf[k] = friction

    # -- hot path ---------------------------------------------------------------
    def step(self, current_a: float) -> None:
        """Advance one control period Ts with ``current_a`` [A] held (ZOH)."""
        m, d = self.model, self.data
        d.ctrl[self.axis.actuator_id] = float(current_a) * self.axis.control_per_amp
        self._step_index += 1
        if self.friction_substeps:
            buf = self._friction_buf
            for k in range(self.substeps_per_sample):
                # The friction of substep k: MuJoCo's constraint force of that step (mj_step
                # computes it from the state at the step's start, as the substep holds it).
                mujoco.mj_step(m, d)
                buf[k] = self._friction_now()
        else:
            mujoco.mj_step(m, d, self.substeps_per_sample)
        self._check_finite()

    def _friction_now(self) -> float:
        """The dry friction's generalized force on the axis of the last step, as T_f [Nm]."""
        d = self.data
        dof = self.axis.dof
        if d.nefc == self._friction_rows:     # only dry friction: its force is the constraints'
            return -float(d.qfrc_constraint[dof]) * self.axis.torque_per_effort_nm
        total = 0.0
        nv = self.model.nv
        for row in range(d.nefc):
            if int(d.efc_type[row]) in _FRICTION_ROWS:
                total += float(d.efc_force[row]) * self._jacobian(row, dof, nv)
        return -total * self.axis.torque_per_effort_nm

    def _jacobian(self, row: int, dof: int, nv: int) -> float:
        d = self.data
        if mujoco.mj_isSparse(self.model):
            start, count = int(d.efc_J_rowadr[row]), int(d.efc_J_rownnz[row])
            cols = d.efc_J_colind[start:start + count]
            hit = np.nonzero(cols == dof)[0]
            return float(d.efc_J[start + hit[0]]) if hit.size else 0.0
        return float(d.efc_J[row * nv + dof])

    def _check_finite(self) -> None:
        d = self.data
        for name in _BLOW_UP_WARNINGS:
            if d.warning[getattr(mujoco.mjtWarning, name)].number:
                raise MujocoStageError(
                    f'the MuJoCo model {self.model_file} blew up at step {self._step_index} '
                    f'(MuJoCo: {_last_warning[0] or name}; an element stiffer than its '
                    'timestep resolves, or a command it cannot take)')
        x = d.qpos[self.axis.qpos]
        if not math.isfinite(x):
            raise MujocoStageError(f'the MuJoCo model {self.model_file} blew up at step '
                                   f'{self._step_index} (position {x})')

    # -- outputs ----------------------------------------------------------------
    @property
    def position_m(self) -> float:
        """The axis' position x [m] (exact, unquantised)."""
        return float(self.data.qpos[self.axis.qpos]) * self.axis.metres_per_unit

    @property
    def velocity_mps(self) -> float:
        """The axis' velocity [m/s]."""
        return float(self.data.qvel[self.axis.dof]) * self.axis.metres_per_unit

    @property
    def step_index(self) -> int:
        """Number of control periods stepped so far."""
        return self._step_index

    @property
    def encoder_counts(self) -> int:
        """round(x / resolution) [counts]."""
        return round(self.position_m / self.encoder_resolution_m)

    @property
    def encoder_position_m(self) -> float:
        """Quantised position [m] = encoder_counts * resolution."""
        return self.encoder_counts * self.encoder_resolution_m

    @property
    def friction_torque_nm(self) -> float:
        """The stage's dry friction T_f [Nm] of the last MuJoCo step."""
        return self._friction_now()

    @property
    def last_period_friction_nm(self) -> array:
        """T_f [Nm] of each MuJoCo step of the last period (without ``friction_substeps``:
        the last step's, repeated). A reused array: copy it to keep it."""
        if not self.friction_substeps:
            friction = self._friction_now()
            buf = self._friction_buf
            for k in range(self.substeps_per_sample):
                buf[k] = friction
        return self._friction_buf
