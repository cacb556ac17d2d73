"""The MuJoCo stage as the graph's plant: ``qg_plant_sim``'s plant node around a MujocoStage.

The node is ``qg_plant_sim.node.PlantNode`` (its name ``plant``, its loop, topics, lockstep
and real time, /clock, episodes and exit codes) with the simulator built from an MJCF file
(``qg_mujoco.stage.MujocoStage``): the model file is the plant; the scenario is the
controller's nominal model, and gives the stage only the sample period, the encoder's
resolution, the initial position and (unless given here) K_T and the lead that convert the
commanded current to the actuator's control. A new episode rebuilds the MuJoCo data at the
model's initial state (``mj_resetData``). A bad file, a missing or ambiguous joint or
actuator, a joint type it cannot map, a model that blows up: one ``error:`` line, exit 2.

    python -m qg_mujoco.node --ros-args -p model_file:=my_axis.xml -p joint:=x
"""

from __future__ import annotations

if __name__ == '__main__':
    from qg_common.early_stop import exit_on_stop_during_imports
    exit_on_stop_during_imports()       # before the seconds of rclpy's imports

import sys
from pathlib import Path

from qg_common.node_runner import run_node
from qg_common.parameters import ParameterSpec
from qg_common.scenario import Scenario
from qg_plant_sim.node import PARAMETERS as PLANT_PARAMETERS
from qg_plant_sim.node import PlantNode

from .stage import MujocoStage, load_model

__all__ = ['MUJOCO_PARAMETERS', 'PARAMETERS', 'paper_stage_file', 'MujocoStageNode', 'main']

MUJOCO_PARAMETERS = (
    ParameterSpec('model_file', '', 'the MJCF file of the stage (empty: the paper\'s stage, '
                  'models/paper_stage.xml)', read_only=True),
    ParameterSpec('joint', '', 'the stage\'s joint: a slide (m) or a hinge (the motor\'s '
                  'angle, rad; x = lead x angle) (empty: the model\'s only joint, else the '
                  'one its actuator drives)', read_only=True),
    ParameterSpec('actuator', '', 'the force actuator on that joint (empty: the model\'s only '
                  'actuator)', read_only=True),
    ParameterSpec('torque_constant_nm_per_a', 0.0, 'K_T of the motor: the commanded current '
                  'to the joint\'s torque [Nm/A] (0: the scenario\'s nominal K_T)',
                  read_only=True, float_range=(0.0, 1000.0)),
    ParameterSpec('lead_m_per_rad', 0.0, 'the lead R: a hinge\'s angle to x, a slide\'s force '
                  'from the motor torque [m/rad] (0: the scenario\'s nominal lead)',
                  read_only=True, float_range=(0.0, 1.0)),
)

# Every parameter of the MuJoCo plant: the plant's and the model's; all read-only.
PARAMETERS = (*PLANT_PARAMETERS, *MUJOCO_PARAMETERS)


def paper_stage_file() -> Path:
    """models/paper_stage.xml: the installed package's copy, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory('qg_mujoco')) / 'models' / 'paper_stage.xml'
        if installed.is_file():
            return installed
    except Exception:  # noqa: BLE001 - not installed (ament's own error types): the source
        pass
    return Path(__file__).resolve().parents[3] / 'models' / 'paper_stage.xml'


class MujocoStageNode(PlantNode):
    """The plant of an MJCF file (module docstring)."""

    parameters = PARAMETERS

    def make_simulator(self, scenario: Scenario) -> MujocoStage:
        params = self.params                 # PlantNode declared them all
        if getattr(self, '_model', None) is None:
            self._model_file = params['model_file'] or str(paper_stage_file())
            self._model = load_model(self._model_file)      # once: each episode only resets
        nominal = scenario.nominal_model
        stage = MujocoStage(
            self._model_file, model=self._model, joint=params['joint'],
            actuator=params['actuator'],
            torque_constant_nm_per_a=(params['torque_constant_nm_per_a']
                                      or nominal.torque_constant_nm_per_a),
            lead_m_per_rad=params['lead_m_per_rad'] or nominal.lead_m_per_rad,
            sample_period_s=scenario.sample_period_s,
            encoder_resolution_m=scenario.plant.encoder_resolution_m,
            initial_position_m=scenario.plant.initial_position_m)
        axis = stage.axis
        self.get_logger().info(
            f'MuJoCo stage {self._model_file}: joint {axis.joint} '
            f'({axis.joint_type}), actuator {axis.actuator}, timestep '
            f'{stage.model.opt.timestep:g} s')
        return stage

    def _reset(self, scenario, settings, friction_substeps: bool) -> None:
        super()._reset(scenario, settings, friction_substeps)
        # Substep by substep only where the diagnostics carry the friction of each.
        self.sim.friction_substeps = friction_substeps


def main(args=None) -> None:
    sys.exit(run_node(MujocoStageNode, args))


if __name__ == '__main__':
    main()
