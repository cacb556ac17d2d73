"""Which plant the graph runs: qg_plant_sim's stage (the default) or a MuJoCo model.

A :class:`PlantChoice` is the plant node's module and its extra parameters, part of the graph's
configuration (``qg_stack.graph.GraphConfig.plant_module`` / ``plant_params``), so the one graph,
its episodes and the kept graph start the same plant. On MuJoCo the model file is the plant:
the scenario's ``plant:`` section (qg_plant_sim's physics) is not used but for the encoder's
resolution and the initial position; the scenario stays the controller's nominal model.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Optional

__all__ = ['PLANTS', 'PLANT_MODULES', 'PlantChoice', 'plant_choice', 'check_plant',
           'plant_node_class']

PLANT_MODULES = {'qg_plant_sim': 'qg_plant_sim.node', 'mujoco': 'qg_mujoco.node'}
PLANTS = tuple(PLANT_MODULES)
# Each plant module's node class (a composed graph builds it in its own process).
_NODE_CLASSES = {'qg_plant_sim.node': 'PlantNode', 'qg_mujoco.node': 'MujocoStageNode'}
MUJOCO_NOTE = ('the model file is the plant; the scenario\'s plant section (qg_plant_sim\'s '
               'physics) is not used but for the encoder resolution and the initial position: '
               'the scenario is the controller\'s nominal model')


@dataclass(frozen=True)
class PlantChoice:
    """The plant node's module and its parameters beyond the plant's own (``params``)."""

    name: str = 'qg_plant_sim'
    model_file: Optional[str] = None
    joint: str = ''
    actuator: str = ''
    params: Dict[str, object] = field(default_factory=dict)

    @property
    def module(self) -> str:
        return PLANT_MODULES[self.name]

    def as_json(self) -> dict:
        """The JSON summary's ``plant``: which plant, its model file and axis (MuJoCo)."""
        if self.name != 'mujoco':
            return {'name': self.name, 'model_file': None}
        return {'name': self.name, 'model_file': self.model_file, 'joint': self.joint,
                'actuator': self.actuator, 'note': MUJOCO_NOTE}


def plant_choice(name: str, model: Optional[Path] = None, joint: str = '',
                 actuator: str = '') -> PlantChoice:
    """The plant of run_stack's ``--plant``/``--model``/``--joint``/``--actuator``."""
    if name != 'mujoco':
        return PlantChoice()
    from qg_mujoco.node import paper_stage_file
    model_file = str(Path(model).resolve()) if model is not None else str(paper_stage_file())
    params = {'model_file': model_file}
    params.update({k: v for k, v in (('joint', joint), ('actuator', actuator)) if v})
    return PlantChoice(name, model_file, joint, actuator, params)


def check_plant(choice: PlantChoice, scenario) -> None:
    """The MuJoCo model loaded and its axis found here, before any node starts: a
    ``qg_mujoco.stage.MujocoStageError`` (one line) for a file the node would refuse."""
    if choice.name != 'mujoco':
        return
    from qg_mujoco.stage import MujocoStage
    nominal = scenario.nominal_model
    MujocoStage(choice.model_file, joint=choice.joint, actuator=choice.actuator,
                torque_constant_nm_per_a=nominal.torque_constant_nm_per_a,
                lead_m_per_rad=nominal.lead_m_per_rad, sample_period_s=scenario.sample_period_s,
                encoder_resolution_m=scenario.plant.encoder_resolution_m)


def plant_node_class(module: str):
    """The plant node class of ``module`` (``PLANT_MODULES``' values); SystemExit (one line)
    for another."""
    if module not in _NODE_CLASSES:
        raise SystemExit(f'error: no plant module {module} (one of {", ".join(_NODE_CLASSES)})')
    import importlib
    return getattr(importlib.import_module(module), _NODE_CLASSES[module])
