"""The controller parameter file the tuner writes, and a reader for any such file (no rclpy).

Written under the ROS 2 wildcard key ``/**`` by default, so a controller of any name or
namespace loads it (``--ros-args --params-file FILE``); ``node`` names one node instead
(``controller``, ``/axis_x/controller``). Pass the file to the controller only: under ``/**``
every node given it would be offered ``mode: proposed``.

By default the same block is repeated under ``controller:`` (COMPAT_NODE_KEY) for readers of
the node-name layout (``yaml['controller']['ros__parameters']``); for the node /controller both
blocks set the same values. A given ``node`` writes that one block only.

``read_parameter_file`` reads what a file says for the step injection whatever its key (the
wildcard, a node name, a namespaced name, nested namespaces, or flat dotted parameter names),
so a script holding the tuned step (run_stack) does not depend on how the file is keyed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Tuple, Union

import yaml

from .errors import TuningError

__all__ = ['DEFAULT_NODE_KEY', 'COMPAT_NODE_KEY', 'DIRECTION_NAMES', 'ParameterFile', 'parameter_file_text',
           'read_parameter_file', 'ParameterFileError']

DEFAULT_NODE_KEY = '/**'
COMPAT_NODE_KEY = 'controller'
DIRECTION_NAMES = {1: 'to_positive', -1: 'to_negative'}


class ParameterFileError(TuningError):
    """A parameter file cannot be read as the tuner's (one line)."""


@dataclass(frozen=True)
class ParameterFile:
    """What a parameter file says: its node key, the mode (None: not set) and the step per
    direction {+1 / -1: (tau_s [s], g_s [A])}."""

    node: str
    mode: Optional[str]
    steps: Dict[int, Tuple[float, float]]

    def step_injection(self) -> Dict[str, Dict[str, float]]:
        """{'to_positive': {'tau_s': .., 'g_s_a': ..}, ...} as in the file."""
        return {DIRECTION_NAMES[d]: {'tau_s': tau, 'g_s_a': g}
                for d, (tau, g) in sorted(self.steps.items(), reverse=True)}


def _yaml_key(node: str) -> str:
    text = node.strip()
    if not text:
        raise ParameterFileError('the node name for the parameter file is empty')
    return text


def parameter_file_text(results: Mapping[int, object], source: str,
                        node: Optional[str] = None, comments: Iterable[str] = ()) -> str:
    """A ROS 2 parameter file: mode proposed and the tuned step of each direction in results
    ({direction: TuningResult-like with tau_s, g_s_a, method, relaxation}). node None: the
    wildcard block and the compatibility block (module docstring); else that node only."""
    keys = [DEFAULT_NODE_KEY, COMPAT_NODE_KEY] if node is None else [_yaml_key(node)]
    lines = [f'# Step injection tuned by qg_tuner from {source}',
             '# load into the controller with: --ros-args --params-file THIS_FILE'
             + (' (any node name: the /** key)' if DEFAULT_NODE_KEY in keys else '')]
    lines += [f'# {line}' for line in comments]
    if node is None:
        lines.append(f'# the {COMPAT_NODE_KEY}: block repeats /** for readers of the older layout')
    for key in keys:
        lines += [f'{key}:', '  ros__parameters:', '    mode: proposed', '    step_injection:']
        for direction, name in DIRECTION_NAMES.items():
            if direction not in results:
                continue
            r = results[direction]
            lines += [f'      {name}:  # {r.method}; relaxation: {r.relaxation}',
                      f'        tau_s: {float(r.tau_s)!r}', f'        g_s_a: {float(r.g_s_a)!r}']
    return '\n'.join(lines) + '\n'


def _parameters_blocks(data: object, prefix: str = '') -> List[Tuple[str, dict]]:
    """(node key, ros__parameters mapping) for every node in a parameter-file mapping."""
    found: List[Tuple[str, dict]] = []
    if not isinstance(data, dict):
        return found
    for key, value in data.items():
        name = f'{prefix}/{key}'.replace('//', '/') if prefix else str(key)
        if key == 'ros__parameters' and isinstance(value, dict):
            found.append((prefix or '/**', value))
        elif isinstance(value, dict):
            found.extend(_parameters_blocks(value, name))
    return found


def _flatten(params: Mapping, prefix: str = '') -> Dict[str, object]:
    out: Dict[str, object] = {}
    for key, value in params.items():
        name = f'{prefix}.{key}' if prefix else str(key)
        if isinstance(value, dict):
            out.update(_flatten(value, name))
        else:
            out[name] = value
    return out


def read_parameter_file(path: Union[str, Path], node: Optional[str] = None) -> ParameterFile:
    """The step injection (and mode) a parameter file sets, whatever node key it uses.

    node: take that node's block (as written in the file); default: the first block that sets
    step_injection.* (the wildcard /**, 'controller', '/ns/controller', ...).
    Raises ParameterFileError (one line).
    """
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ParameterFileError(f'{path}: cannot read it ({" ".join(str(exc).split())})') from None
    except yaml.YAMLError as exc:
        raise ParameterFileError(f'{path}: not YAML ({" ".join(str(exc).split())})') from None
    blocks = _parameters_blocks(data)
    if node is not None:
        blocks = [(key, params) for key, params in blocks if key.strip('/') == node.strip('/')]
    for key, params in blocks:
        flat = _flatten(params)
        steps: Dict[int, Tuple[float, float]] = {}
        for direction, name in DIRECTION_NAMES.items():
            tau = flat.get(f'step_injection.{name}.tau_s')
            g_s = flat.get(f'step_injection.{name}.g_s_a')
            if tau is None and g_s is None:
                continue
            try:
                steps[direction] = (float(tau), float(g_s))
            except (TypeError, ValueError):
                raise ParameterFileError(f'{path}: step_injection.{name} needs numbers tau_s and '
                                         f'g_s_a, got {tau!r} and {g_s!r}') from None
        if steps:
            mode = flat.get('mode')
            return ParameterFile(node=key, mode=None if mode is None else str(mode), steps=steps)
    which = f' for node {node}' if node is not None else ''
    raise ParameterFileError(f'{path}: no step_injection parameters{which} (keys: '
                             f'{", ".join(k for k, _ in _parameters_blocks(data)) or "none"})')
