"""The scenario's schema (no YAML here): one frozen dataclass per section, the bounds that keep
a run sane, and the circle's invariants (``check_circle``), which ``Scenario.with_reference``
checks as the file's reader does. ``qg_common.scenario`` reads a file into these types.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Optional, Tuple, Union

from .errors import ScenarioError

__all__ = [
    'ScenarioError', 'NominalModel', 'DEFAULT_FRICTION_MODEL', 'FrictionParams', 'TwoInertiaParams',
    'PlantParams', 'ControllerParams', 'ReferenceParams', 'CircleReferenceParams', 'REFERENCE_SHAPES',
    'CIRCLE_DIRECTIONS', 'CIRCLE_AXES', 'Scenario', 'check_circle', 'MAX_TURNS',
    'CIRCLE_RADIUS_RANGE_M', 'MAX_FEED_M_PER_MIN', 'MAX_LEAD_ARC_RAD', 'SAMPLE_PERIOD_RANGE_S',
    'MAX_SUBSTEPS_PER_SAMPLE', 'MAX_CYCLES',
]

MAX_TURNS = 10000                       # hours of simulated motion at any usable feed
CIRCLE_RADIUS_RANGE_M = (1e-4, 10.0)    # a grid encoder's 0.1 mm to the longest ballbar
MAX_FEED_M_PER_MIN = 200.0              # far above any machine tool's rapid traverse
MAX_LEAD_ARC_RAD = math.pi / 4          # each reversal at constant feed (module docstring)
# Bounds that keep a run sane (each with its reason in the error).
SAMPLE_PERIOD_RANGE_S = (1e-5, 0.1)     # 100 kHz .. 10 Hz control loops
MAX_SUBSTEPS_PER_SAMPLE = 10000         # the plant's cost grows with it; 100 is the paper's
MAX_CYCLES = 100000                     # ~28 h at the paper's 1 Hz


@dataclass(frozen=True)
class NominalModel:
    """P_n(s) = R K_T / (J_n s^2 + D_n s) of eq. (1), current [A] to position [m]."""

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float


#: The friction model of a ``friction`` section without ``model`` (qg_plant_sim.friction_model
#: holds the models by name and refuses an unknown one).
DEFAULT_FRICTION_MODEL = 'maxwell_slip'


@dataclass(frozen=True)
class FrictionParams:
    """Rolling friction: Tc in the rolling region, pre-rolling width and shape.

    model: the friction model's name (``friction: model``, default ``maxwell_slip``).

    coulomb_torque_positive_nm / coulomb_torque_negative_nm (plant only; None: both equal
    coulomb_torque_nm): a direction-dependent Tc, +Tc_pos rolling in +x and -Tc_neg rolling in
    -x. coulomb_torque_nm is then their mean (the symmetric, hysteretic part; see
    qg_plant_sim.friction.DirectionalRollingFriction).
    """

    coulomb_torque_nm: float
    pre_rolling_displacement_m: float
    shape_exponent: float
    coulomb_torque_positive_nm: Optional[float] = None
    coulomb_torque_negative_nm: Optional[float] = None
    model: str = DEFAULT_FRICTION_MODEL

    @property
    def is_direction_dependent(self) -> bool:
        return (self.coulomb_torque_positive_nm is not None
                and self.coulomb_torque_negative_nm is not None
                and self.coulomb_torque_positive_nm != self.coulomb_torque_negative_nm)

    @property
    def tc_positive_nm(self) -> float:
        """Tc_pos [N m]: the friction while rolling in +x."""
        return (self.coulomb_torque_nm if self.coulomb_torque_positive_nm is None
                else self.coulomb_torque_positive_nm)

    @property
    def tc_negative_nm(self) -> float:
        """Tc_neg [N m] >= 0: the friction is -Tc_neg while rolling in -x."""
        return (self.coulomb_torque_nm if self.coulomb_torque_negative_nm is None
                else self.coulomb_torque_negative_nm)


@dataclass(frozen=True)
class TwoInertiaParams:
    """Two-inertia stage (ref. [11]): motor side and table side coupled by the ball screw.

    All at the motor shaft (rad, N m): motor_inertia_kgm2 J_m (rotor, coupling, screw),
    table_inertia_kgm2 J_t (table mass M as M R^2), stiffness_nm_per_rad k and
    damping_nms_per_rad c of the screw / nut / support-bearing chain, motor_viscosity and
    table_viscosity (D_m, D_t, adding to the plant's total D), and
    motor_side_friction_fraction in [0, 1]: the part of the rolling friction acting on the
    motor side (support bearings); the rest (ball-screw nut and linear guides) acts on the table.
    """

    motor_inertia_kgm2: float
    table_inertia_kgm2: float
    stiffness_nm_per_rad: float
    damping_nms_per_rad: float
    motor_viscosity_nms_per_rad: float
    table_viscosity_nms_per_rad: float
    motor_side_friction_fraction: float = 0.0


@dataclass(frozen=True)
class PlantParams:
    """The simulated stage. Defaults to the nominal model where the file is silent."""

    lead_m_per_rad: float
    torque_constant_nm_per_a: float
    inertia_kgm2: float
    viscosity_nms_per_rad: float
    friction: FrictionParams
    substeps_per_sample: int
    encoder_resolution_m: float
    initial_position_m: float
    initial_friction_direction: int
    two_inertia: Optional[TwoInertiaParams] = None   # None: the rigid stage of eq. (1)
    current_loop_time_constant_s: float = 0.0        # 0: torque = K_T i at once (the paper)
    encoder_noise_std_m: float = 0.0                 # 0: no noise
    encoder_noise_seed: int = 0

    @property
    def variants(self) -> Tuple[str, ...]:
        """The structural plant variants in use (empty: the rigid plant of eq. (1), the
        rigid simulator). Parameter changes (J, D, Tc, shape) are not listed."""
        names = []
        if self.two_inertia is not None:
            names.append('two_inertia')
        if self.friction.is_direction_dependent:
            names.append('direction_dependent_tc')
        if self.current_loop_time_constant_s > 0.0:
            names.append('current_loop_lag')
        if self.encoder_noise_std_m > 0.0:
            names.append('encoder_noise')
        return tuple(names)


@dataclass(frozen=True)
class ControllerParams:
    """Feedback design, current limit and friction-compensation table."""

    closed_loop_bandwidth_hz: float
    current_limit_a: float
    friction_table_resolution_m: float
    friction_table_file: str

    @property
    def closed_loop_pole_rad_s(self) -> float:
        """wc [rad/s]: the closed loop has a quadruple pole at -wc."""
        return 2.0 * math.pi * self.closed_loop_bandwidth_hz


@dataclass(frozen=True)
class ReferenceParams:
    """r(t) = A (1 - cos 2 pi f t) [m], run for ``cycles`` periods (``shape: cosine``, the
    paper's Fig. 6(a) and the default)."""

    amplitude_m: float
    frequency_hz: float
    cycles: int

    @property
    def shape(self) -> str:
        return 'cosine'

    @property
    def duration_s(self) -> float:
        return self.cycles / self.frequency_hz


REFERENCE_SHAPES = ('cosine', 'circle')
CIRCLE_DIRECTIONS = ('ccw', 'cw')
CIRCLE_AXES = ('x', 'y')


@dataclass(frozen=True)
class CircleReferenceParams:
    """One axis of a circle of radius R at feed F (``shape: circle``; ISO 230-4 circular test).

    The path starts at rest on the diagonal where both axes move in +x / +y from rest (315 deg
    for ccw, 135 deg for cw), the angular speed rises to v / R over ``lead_in_s`` (a smooth
    ramp: the angular acceleration is a raised cosine, so the tangential acceleration is
    continuous), runs ``turns`` turns in all and falls to rest over ``lead_out_s`` back at the
    start point. The lead-in and lead-out arcs are below 45 deg, so that every reversal of
    each axis (x at 0 and 180 deg, y at 90 and 270 deg, at a = v^2 / R) is at constant feed.
    See qg_controller.reference.CircleReference.
    """

    radius_m: float
    feed_m_per_min: float
    direction: str
    turns: int
    axis: str
    lead_in_s: float
    lead_out_s: float

    @property
    def shape(self) -> str:
        return 'circle'

    @property
    def speed_m_per_s(self) -> float:
        """v = F / 60 [m/s]."""
        return self.feed_m_per_min / 60.0

    @property
    def angular_speed_rad_s(self) -> float:
        """omega = v / R [rad/s] at constant feed."""
        return self.speed_m_per_s / self.radius_m

    @property
    def reversal_acceleration_m_s2(self) -> float:
        """a = v^2 / R [m/s^2], the acceleration of an axis at its reversal."""
        return self.speed_m_per_s ** 2 / self.radius_m

    @property
    def lead_in_arc_rad(self) -> float:
        return 0.5 * self.angular_speed_rad_s * self.lead_in_s

    @property
    def lead_out_arc_rad(self) -> float:
        return 0.5 * self.angular_speed_rad_s * self.lead_out_s

    @property
    def duration_s(self) -> float:
        """Lead-in, constant feed and lead-out: 2 pi turns / omega + (lead_in + lead_out) / 2."""
        return (2.0 * math.pi * self.turns / self.angular_speed_rad_s
                + 0.5 * (self.lead_in_s + self.lead_out_s))


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    sample_period_s: float
    nominal_model: NominalModel
    friction_model: FrictionParams
    plant: PlantParams
    controller: ControllerParams
    reference: Union[ReferenceParams, CircleReferenceParams]
    source_path: str = ''

    def with_reference(self, **changes: Any) -> 'Scenario':
        """A copy with some reference fields changed (e.g. ``cycles=1``; ``feed_m_per_min=2.0``,
        checked as the file would be: ScenarioError)."""
        reference = replace(self.reference, **changes)
        if isinstance(reference, CircleReferenceParams):
            check_circle(reference, f'{self.source_path or self.name}: reference')
        return replace(self, reference=reference)


def check_circle(params: CircleReferenceParams, where: str) -> CircleReferenceParams:
    """The bounds of a circle's parameters, each with its reason (ScenarioError)."""
    low, high = CIRCLE_RADIUS_RANGE_M
    if not low <= params.radius_m <= high:
        raise ScenarioError(f'{where}: "radius_m" must be within [{low:g}, {high:g}] m, '
                            f'got {params.radius_m!r}')
    if not 0.0 < params.feed_m_per_min <= MAX_FEED_M_PER_MIN:
        raise ScenarioError(f'{where}: "feed_m_per_min" must be within (0, {MAX_FEED_M_PER_MIN:g}]'
                            f' m/min (the feed is in m/min), got {params.feed_m_per_min!r}')
    if params.direction not in CIRCLE_DIRECTIONS:
        raise ScenarioError(f'{where}: "direction" must be one of {", ".join(CIRCLE_DIRECTIONS)}, '
                            f'got {params.direction!r}')
    if params.axis not in CIRCLE_AXES:
        raise ScenarioError(f'{where}: "axis" must be one of {", ".join(CIRCLE_AXES)}, '
                            f'got {params.axis!r}')
    if isinstance(params.turns, bool) or not isinstance(params.turns, int) \
            or not 1 <= params.turns <= MAX_TURNS:
        raise ScenarioError(f'{where}: "turns" must be an integer in [1, {MAX_TURNS}], '
                            f'got {params.turns!r}')
    for key in ('lead_in_s', 'lead_out_s'):
        value = getattr(params, key)
        if not (math.isfinite(value) and value > 0.0):
            raise ScenarioError(f'{where}: "{key}" must be finite and > 0, got {value!r}')
    for key, arc in (('lead_in_s', params.lead_in_arc_rad),
                     ('lead_out_s', params.lead_out_arc_rad)):
        if not arc < MAX_LEAD_ARC_RAD:
            raise ScenarioError(
                f'{where}: "{key}" {getattr(params, key)!r} s gives a ramp arc of '
                f'{math.degrees(arc):.1f} deg at {params.angular_speed_rad_s:.4g} rad/s; it must '
                f'be below 45 deg (below {2 * MAX_LEAD_ARC_RAD / params.angular_speed_rad_s:.4g} '
                's) so that every reversal is at constant feed')
    return params

