"""The interface of a friction model of the simulated stage, and the registry of the models.

Adding a friction model: one class implementing :class:`FrictionModel`, and one entry in
:data:`FRICTION_MODELS` (its name, the scenario's ``friction: model`` value, to its builder).

The stepping (``qg_plant_sim.stepping``), the factory and the friction-table writer use a
friction model through this interface only. A builder makes the model of one side of the stage
from the scenario's ``FrictionParams``: ``share`` of the friction (the two-inertia stage splits
it between the table and the motor side), at rest at ``initial_position_m`` [m] in the rolling
region, having last moved in ``initial_direction`` (+1 or -1).
"""

from __future__ import annotations

from typing import Callable, Dict, Protocol, runtime_checkable

from qg_common.errors import ScenarioError
from qg_common.scenario import DEFAULT_FRICTION_MODEL, FrictionParams

from .friction import DirectionalRollingFriction, RollingFriction

__all__ = ['FrictionModel', 'FrictionModelBuilder', 'FRICTION_MODELS', 'UnknownFrictionModelError',
           'friction_model_builder', 'build_friction_model']


@runtime_checkable
class FrictionModel(Protocol):
    """Friction torque [N m] at the motor shaft as a function of the position history [m].

    Sign convention: the torque opposes motion, J theta'' + D theta' = K_T i - T_rf. The
    rolling region is where the torque depends on the direction of motion only; the stepping
    takes one exact Ts step there (``qg_plant_sim.stepping``), so a model must keep its torque
    at ``rolling_torque_nm(direction)`` while it is rolling and the position moves on in
    ``direction``.
    """

    def torque_at(self, position_m: float) -> float:
        """Move to ``position_m`` [m] and return the friction torque there [N m]."""
        ...

    def rolling_torque_nm(self, direction: int) -> float:
        """The torque while rolling in ``direction`` (+1 or -1) [N m]."""
        ...

    def reset(self, position_m: float, direction: int) -> None:
        """At rest at ``position_m`` [m] in the rolling region, having last moved in ``direction``."""
        ...

    def reversal_branch_torque_nm(self, displacement_m: float) -> float:
        """The odd-symmetric part of the branch after a reversal from the rolling region,
        ``displacement_m`` [m] >= 0 from it, towards +x [N m]: the friction table's values."""
        ...

    def copy(self) -> 'FrictionModel':
        """An independent copy with the same parameters and state."""
        ...

    @property
    def is_rolling(self) -> bool:
        """True in the rolling region: the torque is ``rolling_torque_nm(direction)``."""
        ...

    @property
    def direction(self) -> int:
        """Sign of the last non-zero motion, +1 or -1."""
        ...

    @property
    def position_m(self) -> float:
        """The last evaluated position [m]."""
        ...

    @property
    def torque_nm(self) -> float:
        """The torque at the last evaluated position [N m]."""
        ...

    @property
    def pre_rolling_displacement_m(self) -> float:
        """Displacement after a reversal from the rolling region beyond which the torque is
        the rolling torque again [m]: the width of the friction table."""
        ...

    @property
    def is_frictionless(self) -> bool:
        """True when every torque of the model is zero (a side of the stage without friction)."""
        ...

    @property
    def branch_formula(self) -> str:
        """The branch with the model's parameters, one line of text (the table's provenance)."""
        ...


FrictionModelBuilder = Callable[[FrictionParams, float, float, int], FrictionModel]


def _maxwell_slip(params: FrictionParams, share: float, initial_position_m: float,
                  initial_direction: int) -> FrictionModel:
    """The rate-independent Maxwell-slip (Iwan) model of ``qg_plant_sim.friction``; with a
    direction-dependent Tc its directional form."""
    if not params.is_direction_dependent:
        return RollingFriction(share * params.coulomb_torque_nm, params.pre_rolling_displacement_m,
                               params.shape_exponent, initial_position_m, initial_direction)
    return DirectionalRollingFriction(share * params.tc_positive_nm, share * params.tc_negative_nm,
                                      params.pre_rolling_displacement_m, params.shape_exponent,
                                      initial_position_m, initial_direction)


#: The friction models by the name a scenario gives in ``friction: model``.
FRICTION_MODELS: Dict[str, FrictionModelBuilder] = {
    DEFAULT_FRICTION_MODEL: _maxwell_slip,
}


class UnknownFrictionModelError(ScenarioError):
    """A scenario names a friction model that is not in FRICTION_MODELS."""


def friction_model_builder(name: str, where: str = 'friction') -> FrictionModelBuilder:
    """The builder of the model ``name``; ``where`` starts the error of an unknown name."""
    try:
        return FRICTION_MODELS[name]
    except KeyError:
        raise UnknownFrictionModelError(
            f'{where}: unknown friction model "{name}" (known: {", ".join(FRICTION_MODELS)})'
        ) from None


def build_friction_model(params: FrictionParams, *, share: float = 1.0,
                         initial_position_m: float = 0.0, initial_direction: int = -1,
                         where: str = 'friction') -> FrictionModel:
    """The model ``params.model`` with ``share`` of the friction of ``params``, at rest."""
    builder = friction_model_builder(params.model, where)
    return builder(params, share, initial_position_m, initial_direction)
