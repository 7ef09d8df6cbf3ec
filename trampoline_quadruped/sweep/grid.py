"""
Swept keys and the grid of points.

A key is either a controller parameter ``NODE.PARAM`` (``balance_generator.k_py``; NODE one
of the four controller nodes) or a twin key ``sim.KEY`` (``sim.trampoline.stiffness``, see
:data:`trampoline_quadruped.sim.config.TWIN_KEYS`). ``--set KEY=v1,v2,...`` gives its values;
each value is YAML (``3000``, ``0.25``, ``true``, ``plate``). Points are the cartesian product
of the keys' values in the order given (the first key varies slowest).

Each value is checked alone when it is parsed (node values against the node's spec table,
twin values by loading the twin with only that value changed); a point whose *combination*
of values is invalid (a cross-field rule) fails where it runs and becomes an error row.
"""
from dataclasses import dataclass
import itertools
from typing import Any, Dict, List, Mapping, Sequence, Tuple

import yaml

from ..core import params as core_params
from ..core.controller import NODES
from ..sim.config import check_twin_key, set_twin_values, sim_config_from_doc


@dataclass(frozen=True)
class SweptKey:
    """
    One swept key: ``node`` (a controller node, or ``'sim'``), ``name`` and its ``values``.

    ``name`` is the parameter name for a node, the twin key (no ``sim.``) for the twin.
    """

    node: str
    name: str
    values: Tuple[Any, ...]

    @property
    def key(self) -> str:
        """The key as written on the command line (``balance_generator.k_py``)."""
        return f'{self.node}.{self.name}'


def _parse_value(text: str, where: str) -> Any:
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        raise ValueError(f'{where}: cannot parse value {text!r}') from None
    if isinstance(v, str):
        try:
            return float(v)  # YAML 1.1 reads 1e4 as a string
        except ValueError:
            pass
    return v


def parse_set(text: str, sim_doc: Mapping) -> SweptKey:
    """
    Parse ``KEY=v1,v2,...`` and check each value alone.

    :param text: the ``--set`` argument.
    :param sim_doc: the base sim.yaml document (twin values are checked on it).
    :raises ValueError: one line naming the problem (syntax, unknown key, invalid value).
    """
    key, eq, rest = str(text).partition('=')
    key = key.strip()
    if not eq or not key or '.' not in key:
        raise ValueError(f'--set {text!r}: expected NODE.PARAM=v1,v2,... or '
                         'sim.KEY=v1,v2,...')
    parts = [p.strip() for p in rest.split(',')]
    if not parts or any(p == '' for p in parts):
        raise ValueError(f'--set {text!r}: empty value in the list')
    where = f'--set {key}'
    node, _, name = key.partition('.')
    raw = [_parse_value(p, where) for p in parts]
    if node == 'sim':
        name = check_twin_key(key)
        for v in raw:
            try:
                sim_config_from_doc(set_twin_values(sim_doc, {name: v}), where)
            except ValueError as exc:
                raise ValueError(str(exc).replace(f'{where}: ', f'{where}={v}: ', 1)) from None
        values = tuple(raw)
    elif node in NODES:
        spec = core_params.specs_for(node).get(name)
        if spec is not None and spec.kind == 'double':
            # 3000 on a command line means 3000.0 (a params file would be strict)
            raw = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                   for v in raw]
        try:
            values = tuple(core_params.validate_value(node, name, v) for v in raw)
        except ValueError as exc:
            raise ValueError(f'--set: {exc}') from None
    else:
        raise ValueError(f'{where}: unknown node {node!r}; use one of {", ".join(NODES)} '
                         '(NODE.PARAM) or sim.KEY for the twin')
    if len(set(map(repr, values))) != len(values):
        raise ValueError(f'{where}: a value is listed twice')
    return SweptKey(node, name, values)


def check_unique(keys: Sequence[SweptKey]) -> None:
    """Raise ValueError if a key is swept twice."""
    seen = set()
    for k in keys:
        if k.key in seen:
            raise ValueError(f'--set {k.key}: given twice')
        seen.add(k.key)


def column_names(keys: Sequence[SweptKey], reserved: Sequence[str] = ()) -> List[str]:
    """
    Return the column name of each key.

    That is its last part (``k_py``, ``stiffness``) unless that is shared with another key
    or a reserved column (``seed``, a metric), then the whole key.
    """
    short = [k.name.rsplit('.', 1)[-1] for k in keys]
    out = []
    for k, s in zip(keys, short):
        clash = short.count(s) > 1 or s in reserved
        out.append(k.key if clash else s)
    return out


def points(keys: Sequence[SweptKey]) -> List[Dict[str, Any]]:
    """Return the grid: a list of {key: value}, first key slowest ([{}] with no keys)."""
    combos = itertools.product(*(k.values for k in keys))
    return [{k.key: v for k, v in zip(keys, combo)} for combo in combos]


def split_point(point: Mapping[str, Any]) -> Tuple[Dict[str, Dict[str, Any]], Dict[str, Any]]:
    """Split a point into (node -> {param: value}, twin key -> value)."""
    nodes: Dict[str, Dict[str, Any]] = {}
    sim: Dict[str, Any] = {}
    for key, v in point.items():
        node, _, name = key.partition('.')
        if node == 'sim':
            sim[name] = v
        else:
            nodes.setdefault(node, {})[name] = v
    return nodes, sim
