"""Locate and load the YAML data files (motors, propellants, scenarios, rockets).

A data file is named either by a path or by its stem, looked up in the shipped
``data/<kind>/`` folder of the owning package (``srm_stand`` for motors, propellants and
scenarios). Users edit copies of these files; nothing here hard-codes their values.
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import yaml

from srm_stand.errors import DataFileError

__all__ = ['load_yaml', 'require', 'resolve', 'shipped']

#: libyaml's safe loader when PyYAML has it (same documents, ~10x faster: motor and
#: propellant files are read once per firing by srm campaign), else the pure-Python one.
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def shipped(kind: str, *, package: str = 'srm_stand') -> list[str]:
    """Names (stems) of the shipped data files of one kind, sorted."""
    folder = resources.files(package) / 'data' / kind
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith('.yaml'))


def resolve(kind: str, name_or_path: str | Path, *, package: str = 'srm_stand') -> Path:
    """Path of a data file given as a path or as the stem of a shipped file.

    Raises
    ------
    DataFileError
        Neither a file of that path nor a shipped ``<kind>`` of that name exists.
    """
    candidate = Path(name_or_path)
    if candidate.suffix in ('.yaml', '.yml') or candidate.parent != Path('.'):
        if not candidate.is_file():
            raise DataFileError(f'{candidate}: {kind[:-1]} data file not found')
        return candidate
    folder = resources.files(package) / 'data' / kind
    path = Path(str(folder / f'{name_or_path}.yaml'))
    if not path.is_file():
        known = ', '.join(shipped(kind, package=package)) or 'none'
        raise DataFileError(f'unknown {kind[:-1]} {str(name_or_path)!r} (shipped: {known})')
    return path


def load_yaml(kind: str, name_or_path: str | Path, *, package: str = 'srm_stand') -> dict[str, Any]:
    """Load one data file into a dict; its path is stored under the key ``_path``.

    Raises
    ------
    DataFileError
        The file is missing, is not valid YAML, or is not a mapping at top level.
    """
    path = resolve(kind, name_or_path, package=package)
    try:
        data = yaml.load(path.read_text(), Loader=_LOADER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f':{mark.line + 1}' if mark is not None else ''
        raise DataFileError(f'{path}{where}: invalid YAML ({getattr(exc, "problem", exc)})') from None
    if not isinstance(data, dict):
        raise DataFileError(f'{path}: expected a mapping at top level, got {type(data).__name__}')
    data['_path'] = str(path)
    return data


def require(data: Mapping[str, Any], path: str, key: str) -> Any:
    """``data[a][b]...`` for the dotted ``key`` of a loaded data file.

    Raises
    ------
    DataFileError
        ``'<path>: missing key '<key>''`` when any level of the key is absent.
    """
    node: Any = data
    for part in key.split('.'):
        if not isinstance(node, Mapping) or part not in node:
            raise DataFileError(f'{path}: missing key {key!r}')
        node = node[part]
    return node
