"""Parameter files: a ROS parameter file's YAML read (a regular file of at most 1 MB, a key given
twice refused with the lines of both, numbers as ROS reads them, the `/**/NODE` sections of a
namespaced node) into the sled's configuration, and a configuration written back as one (no ROS).

    cfg = load_config('config/holloman_1961.yaml')      # resolved against parameters.SPECS
    text = to_parameter_yaml(cfg)
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from .parameters import NODE_NAME, NODE_NAMES, names, resolve, spec_of
from .units import ConfigError


def _flatten(tree: Mapping, prefix: str = '', lines: dict | None = None) -> dict[str, Any]:
    """Dotted names of a nested mapping; one name given twice (dotted and nested) is refused,
    with the lines of both where the YAML loader noted them (LinedDict)."""
    flat: dict[str, Any] = {}
    lines = {} if lines is None else lines
    for key, value in tree.items():
        name = f'{prefix}{key}'
        line = getattr(tree, 'lines', {}).get(key)
        known = dict(lines)  # the lines of the names so far (the nested ones' are added below)
        inner = _flatten(value, name + '.', lines) if isinstance(value, Mapping) else {name: value}
        for dotted in inner:
            if dotted in flat:
                first, second = known.get(dotted), lines.get(dotted) if isinstance(value, Mapping) else line
                where = f' (lines {first} and {second})' if first and second else ''
                raise ConfigError(f'{dotted!r} is given twice{where}: once dotted, once nested')
        if not isinstance(value, Mapping):
            lines[name] = line
        flat.update(inner)
    return flat


MAX_PARAMETER_FILE_BYTES = 1_000_000  # a parameter file is a few kB (the reference: 6 kB); more is not one


def read_text(path: str | Path, max_bytes: int = MAX_PARAMETER_FILE_BYTES) -> str:
    """A parameter file's text, checked before it is read: a regular file (not /dev/zero, a
    folder or a pipe) of at most `max_bytes`; ConfigError naming it otherwise."""
    path = Path(path)
    try:
        if not path.exists():
            raise ConfigError(f'{path}: no such file')
        if not path.is_file():
            raise ConfigError(f'{path}: not a regular file')
        if path.stat().st_size > max_bytes:
            raise ConfigError(f'{path}: {path.stat().st_size / 1e6:.1f} MB: larger than a parameter file can be '
                              f'({max_bytes // 1_000_000} MB)')
        return path.read_text()
    except (PermissionError, UnicodeDecodeError) as exc:
        raise ConfigError(f'{path}: cannot read: {exc.__class__.__name__}') from None


def read_parameter_file(path: str | Path, node: str) -> dict[str, Any]:
    """The flattened `ros__parameters` of `node` in a ROS 2 parameter file.

    Sections for `node`, `/node`, `/**/node` (the node in any namespace) and the wildcard `/**`
    are merged (the node's own win), as rcl does. Missing file, empty file, invalid YAML, a key
    given twice: ConfigError naming the file.
    """
    return parse_parameters(read_text(path), node, str(path))


class NumberLoader(getattr(yaml, 'CSafeLoader', yaml.SafeLoader)):
    """YAML that reads numbers as ROS's parameter parser does: 5e-05, 1E3 and 1.5e3 are
    floats (YAML 1.1, PyYAML's default, keeps an exponent without a dot or without a sign
    as a string); strings stay strings. On libyaml's parser where PyYAML has it (ten times
    the pure-Python one's speed)."""


class LinedDict(dict):
    """A YAML mapping that remembers each key's line (`lines`), for messages that name them."""
    lines: dict


def _mapping(loader, node, deep=False):
    """A mapping, refusing a key given twice in it (PyYAML would keep the last silently; rcl's
    parser refuses it too), naming both lines."""
    out, seen = LinedDict(), {}
    loader.flatten_mapping(node)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=deep)
        line = key_node.start_mark.line + 1
        if key in seen:
            raise ConfigError(f'{key!r} is given twice (lines {seen[key]} and {line})')
        seen[key] = line
        out[key] = loader.construct_object(value_node, deep=deep)
    out.lines = seen
    return out


NumberLoader.add_constructor('tag:yaml.org,2002:map', _mapping)
NumberLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def load_yaml(text: str):
    """A YAML document, its numbers read as ROS reads them (NumberLoader)."""
    return yaml.load(text, Loader=NumberLoader)


def parse_parameters(text: str, node: str, source: str = 'configuration') -> dict[str, Any]:
    """read_parameter_file on text (a parameter file's content, or a /sled/config message)."""
    try:
        doc = load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise ConfigError(f'{source}: invalid YAML{where}: {getattr(exc, "problem", exc)}') from None
    except ConfigError as exc:  # a key given twice
        raise ConfigError(f'{source}: {exc}') from None
    if doc is None:
        raise ConfigError(f'{source}: the file is empty')
    if not isinstance(doc, Mapping):
        raise ConfigError(f'{source}: expected a mapping of node names to ros__parameters')
    merged: dict[str, Any] = {}
    found = False
    for section in ('/**', f'/**/{node}', node, f'/{node}'):  # the node's own last: they win
        body = doc.get(section)
        if body is None:
            continue
        if not isinstance(body, Mapping) or not isinstance(body.get('ros__parameters'), Mapping):
            raise ConfigError(f'{source}: {section}: expected a ros__parameters mapping')
        try:
            merged.update(_flatten(body['ros__parameters']))
        except ConfigError as exc:
            raise ConfigError(f'{source}: {exc}') from None
        found = True
    if not found and not any(isinstance(v, Mapping) and 'ros__parameters' in v for v in doc.values()):
        raise ConfigError(f'{source}: no ros__parameters section (expected "{node}: ros__parameters: ...")')
    return merged


def check_sections(path: str | Path) -> None:
    """A sled parameter file has a sled_params (or '/**') section and no section for a node
    that does not exist (a misspelled one would be silently ignored): ConfigError naming
    the sections it has."""
    try:
        doc = load_yaml(read_text(path))
    except (yaml.YAMLError, ConfigError):
        return  # read_parameter_file says what is wrong with it
    if not isinstance(doc, Mapping):
        return
    known = {*NODE_NAMES, *(f'/{n}' for n in NODE_NAMES), *(f'/**/{n}' for n in NODE_NAMES), '/**', IDENTIFIED}
    sections = ', '.join(map(str, doc)) or 'none'
    unknown = [str(s) for s in doc if s not in known]
    if unknown:
        raise ConfigError(f'{path}: unknown section {unknown[0]!r}: a parameter file configures '
                          f'{", ".join(NODE_NAMES)} (as NODE, /NODE or /**/NODE) or /** (it has {sections})')
    if not {NODE_NAME, f'/{NODE_NAME}', f'/**/{NODE_NAME}', '/**'} & set(doc):
        raise ConfigError(f'{path}: no {NODE_NAME} section (it has {sections})')


IDENTIFIED = 'sled_identification'  # the section of an identified sled's file: each fitted parameter's interval


def identified_yaml(nominal: str | Path | None, cfg: Mapping[str, Any], intervals: Mapping[str, tuple[float, float]],
                    source: str, correlation: Sequence[Sequence[float]] = ()) -> str:
    """The nominal parameter file with the identified configuration `cfg` in its sled_params and
    a section `sled_identification` beside it: `source` (the bag), `fitted` (the names), for
    each its 95 % interval as `<name>.ci95: [lo, hi]`, and the estimates' `correlation`, row by
    row in the order of `fitted` (a ROS parameter file: nodes ignore it; a parameter is at most
    a list, so the matrix is flat)."""
    doc = (load_yaml(read_text(nominal)) or {}) if nominal is not None else {}  # (its other nodes' sections kept)
    doc = {key: value for key, value in doc.items() if key not in (NODE_NAME, f'/{NODE_NAME}', f'/**/{NODE_NAME}')}
    section = {'source': str(source), 'fitted': list(intervals),
               **nested({f'{name}.ci95': [float(low), float(high)] for name, (low, high) in intervals.items()})}
    if len(correlation):
        section['correlation'] = [float(r) for row in correlation for r in row]
    return yaml.safe_dump(_plain({NODE_NAME: {'ros__parameters': nested({n: cfg[n] for n in names(cfg)})}, **doc,
                                  IDENTIFIED: {'ros__parameters': section}}), sort_keys=False)


def nested(values: Mapping[str, Any]) -> dict[str, Any]:
    """Dotted names as the nested keys of a ROS parameter file: {'a.b': 1} -> {'a': {'b': 1}}."""
    tree: dict[str, Any] = {}
    for name, value in values.items():
        node = tree
        *parents, leaf = name.split('.')
        for part in parents:
            node = node.setdefault(part, {})
        node[leaf] = value
    return tree


def _plain(value):
    """Mappings as dicts, sequences as lists, all the way down (what yaml.safe_dump writes)."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


CORRELATION_SLACK = 1e-9  # a recorded correlation's eigenvalues may be this far below 0 (rounding)


def read_identified(path: str | Path) -> tuple[dict[str, tuple[float, float]], np.ndarray | None]:
    """({parameter: its 95 % interval (lo, hi)}, their correlation matrix in that order, or None
    where the file records none) of an identified sled's file (`sled identify --save`); ({},
    None) for a file without them. ConfigError for what cannot be used."""
    import numpy as np
    text = read_text(path)
    doc = load_yaml(text)
    if not isinstance(doc, Mapping) or IDENTIFIED not in doc:
        return {}, None
    values = parse_parameters(text, IDENTIFIED, str(path))
    out = {}
    for name in values.get('fitted') or []:
        interval = values.get(f'{name}.ci95')
        if spec_of(name) is None or not (isinstance(interval, list) and len(interval) == 2
                                      and all(isinstance(v, (int, float)) for v in interval)
                                      and interval[0] <= interval[1]):
            raise ConfigError(f'{path}: {IDENTIFIED}: {name}: expected a known parameter with ci95 [lo, hi]')
        out[name] = (float(interval[0]), float(interval[1]))
    flat = values.get('correlation')
    if flat is None:
        return out, None
    r = np.array(flat, dtype=float) if isinstance(flat, list) and all(
        isinstance(v, (int, float)) for v in flat) else np.zeros(0)
    if r.size != len(out) ** 2 or not np.all(np.isfinite(r)):
        raise ConfigError(f'{path}: {IDENTIFIED}: correlation: expected {len(out)} x {len(out)} numbers, row by row')
    r = r.reshape(len(out), len(out))
    if not (np.allclose(r, r.T) and np.allclose(np.diag(r), 1.0) and np.linalg.eigvalsh(r).min() > -CORRELATION_SLACK):
        raise ConfigError(f'{path}: {IDENTIFIED}: correlation: not a correlation matrix (symmetric, ones on '
                          'its diagonal, no negative eigenvalue)')
    return out, r


def load_config(path: str | Path) -> dict[str, Any]:
    """The complete, checked sled configuration from a parameter file (section sled_params).

    Unknown names, wrong types and invalid values raise ConfigError with the file and key.
    Relative `profile.file` / `rail.file` paths are taken relative to the parameter file.
    """
    path = Path(path)
    check_sections(path)
    values = read_parameter_file(path, NODE_NAME)
    values.pop('use_sim_time', None)  # a standard ROS parameter every node has
    for key in ('profile.file', 'rail.file'):
        value = values.get(key)
        if isinstance(value, str) and value and not Path(value).is_absolute():
            values[key] = str((path.parent / value).resolve())
    return resolve(values, source=str(path))


def from_parameter_yaml(text: str, source: str = 'configuration') -> dict[str, Any]:
    """The complete, checked configuration of a parameter file's text (section sled_params): the
    inverse of to_parameter_yaml, for a /sled/config message. ConfigError naming `source`."""
    return resolve(parse_parameters(text, NODE_NAME, source), source=source)


def to_parameter_yaml(cfg: Mapping[str, Any], node: str = NODE_NAME) -> str:
    """A complete configuration as a ROS parameter file (nested keys)."""
    return yaml.safe_dump({node: {'ros__parameters': nested({name: cfg[name] for name in names(cfg)})}},
                          sort_keys=False)
