"""Write the controller's friction-table file from a friction model of a scenario.

The controller reads only a table file (``qg_common.friction_table_file``); this tool makes one
from the simulator's friction model, as a stand-in for a table measured on a machine (the
paper's ref. [6] table is data-based). ``--friction nominal`` (default) samples the scenario's
``friction_model`` (what the controller is told; for the default scenario the plant itself);
``--friction plant`` the simulated plant's own friction (its Tc and shape; for a
direction-dependent Tc, their mean). Any model of the registry (``friction_model``) is sampled
through its ``reversal_branch_torque_nm``. Every table in ``scenarios/friction_tables/`` was written
by this tool; a test checks that it still writes the same bytes.

    ros2 run qg_plant_sim write_friction_table --out table.csv [--scenario FILE]
        [--friction nominal|plant] [--resolution-m 1e-7]
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import List, Optional, Sequence, Tuple

from qg_common.errors import EXIT_USER_ERROR, QgError, one_line
from qg_common.friction_table_file import write_table_csv
from qg_common.scenario import FrictionParams, load_scenario

from .friction_model import build_friction_model

__all__ = ['FrictionTableWriterError', 'model_friction_table', 'main']


class FrictionTableWriterError(QgError, ValueError):
    """The table cannot be made with these settings."""


def model_friction_table(friction: FrictionParams, resolution_m: float,
                         where: str = 'friction') -> Tuple[List[float], List[float]]:
    """(displacement [m], torque [N m]) of the reversal branch to +x of the friction model of
    ``friction`` (its odd-symmetric part, ``FrictionModel.reversal_branch_torque_nm``), every
    ``resolution_m`` over 0..d_pr (d_pr itself always included); the rolling region is the
    last value. ``where`` starts the error of an unknown model."""
    model = build_friction_model(friction, where=where)
    width = model.pre_rolling_displacement_m
    if not (math.isfinite(resolution_m) and resolution_m > 0.0):
        raise FrictionTableWriterError(
            f'friction table: resolution must be finite and > 0, got {resolution_m!r}')
    if resolution_m > width:
        raise FrictionTableWriterError(f'friction table: resolution {resolution_m!r} m exceeds '
                                       f'the pre-rolling width {width!r} m')
    count = int(math.floor(width / resolution_m + 1e-9))
    grid = [i * resolution_m for i in range(count + 1)]
    if width - grid[-1] > 1e-6 * resolution_m:
        grid.append(width)
    else:
        grid[-1] = width
    torque = [model.reversal_branch_torque_nm(d) for d in grid]
    return grid, torque


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='write_friction_table',
        description='Write a friction-table file (CSV) from the friction model of a scenario.')
    parser.add_argument('--out', required=True, help='the CSV file to write')
    parser.add_argument('--scenario', default='', help='scenario file (default: the default one)')
    parser.add_argument('--friction', choices=('nominal', 'plant'), default='nominal',
                        help="nominal: the scenario's friction_model; plant: the simulated plant's")
    parser.add_argument('--resolution-m', type=float, default=None,
                        help='grid step [m] (default: controller.friction_table_resolution_m)')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario or None, require_friction_table=False)
        section = 'friction_model' if args.friction == 'nominal' else 'plant: friction'
        friction = (scenario.friction_model if args.friction == 'nominal'
                    else scenario.plant.friction)
        resolution_m = (scenario.controller.friction_table_resolution_m
                        if args.resolution_m is None else args.resolution_m)
        where = f'{scenario.source_path or scenario.name}: {section}'
        grid, torque = model_friction_table(friction, resolution_m, where)
        write_table_csv(args.out, grid, torque, provenance=[
            f'source: {args.friction} friction model of scenario "{scenario.name}"',
            build_friction_model(friction, where=where).branch_formula,
            f'resolution {resolution_m!r} m; written by qg_plant_sim write_friction_table'])
    except QgError as exc:
        sys.stderr.write(f'error: {one_line(exc)}\n')
        return EXIT_USER_ERROR
    except OSError as exc:
        sys.stderr.write(f'error: cannot write {args.out}: {exc.strerror or exc}\n')
        return EXIT_USER_ERROR
    print(f'wrote {args.out}: {len(grid)} points over 0..{grid[-1]:.3g} m')
    return 0


if __name__ == '__main__':
    sys.exit(main())
