"""
One closed-loop run per point and seed, and the results table.

A :class:`Task` carries everything a worker needs as plain values (the resolved controller
parameters, the sim.yaml document, the robot geometry), so a worker on another machine
needs this package but none of the user's files. :func:`run_task` runs on the worker and
never raises: a failed run comes back with its error.

Table (``results.csv``, one row per point x seed, sorted by point then seed): ``point``
(index in the grid), one column per swept key (:func:`~.grid.column_names`), ``seed``,
every scalar of the run summary (:data:`METRICS`, as
:func:`trampoline_quadruped.analysis.metrics.compute_metrics` defines them), ``error``
(empty when the run finished). Values are Python ``repr`` of floats, so equal tables are
bit-identical runs; a failed run has empty metric cells.
"""
import csv
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .grid import column_names, points, split_point, SweptKey
from ..analysis.metrics import compute_metrics
from ..core.robot import RobotConfig
from ..sim import closed_loop

#: the scalar metrics of a run, in table order
METRICS: Tuple[str, ...] = tuple(
    k for k, v in compute_metrics(np.arange(3) * 0.005, np.zeros((3, 4), bool),
                                  np.zeros((3, 3))).items() if not isinstance(v, list))


@dataclass(frozen=True)
class Task:
    """One run: point ``index`` x ``seed`` (see :func:`closed_loop.run_summary`)."""

    index: int
    seed: int
    params: Mapping[str, Mapping[str, Any]]
    sim_doc: Mapping
    sim_values: Mapping[str, Any]
    robot: RobotConfig
    duration_s: float
    metrics_from_s: float = 0.0
    pushes: Tuple[closed_loop.Push, ...] = ()
    kick_pitch: float = 0.0


def run_task(task: Task) -> Dict[str, Any]:
    """Run one task (on a worker): ``{'summary': {...}, 'error': ''}`` or the error text."""
    try:
        s = closed_loop.run_summary(
            task.duration_s, task.params, task.sim_values, seed=task.seed, sim=task.sim_doc,
            robot=task.robot, pushes=task.pushes, metrics_from_s=task.metrics_from_s,
            kick_pitch=task.kick_pitch)
        return {'summary': s, 'error': ''}
    except Exception as exc:  # noqa: B902 - every failure of a run becomes its row
        text = str(exc).splitlines()[0] if str(exc) else ''
        return {'summary': {}, 'error': f'{type(exc).__name__}: {text}'}


@dataclass
class Sweep:
    """
    The grid x seeds of one sweep and its rows as they come in.

    :param base_params: controller node -> parameters before the swept ones.
    """

    keys: Sequence[SweptKey]
    seeds: Sequence[int]
    base_params: Mapping[str, Mapping[str, Any]]
    sim_doc: Mapping
    robot: RobotConfig
    duration_s: float
    metrics_from_s: float = 0.0
    pushes: Tuple[closed_loop.Push, ...] = ()
    kick_pitch: float = 0.0
    rows: Dict[int, Dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self):
        self.grid = points(self.keys)
        self.columns = column_names(self.keys, reserved=('point', 'seed', 'error') + METRICS)

    def tasks(self) -> List[Task]:
        """One task per point x seed, point-major."""
        out = []
        for i, point in enumerate(self.grid):
            nodes, sim_values = split_point(point)
            params = {n: {**v, **nodes.get(n, {})} for n, v in self.base_params.items()}
            for seed in self.seeds:
                out.append(Task(i, int(seed), params, self.sim_doc, sim_values, self.robot,
                                self.duration_s, self.metrics_from_s, self.pushes,
                                self.kick_pitch))
        return out

    def keys_for_dask(self, tag: str) -> List[str]:
        """Return unique task keys (``tag`` tells one sweep from another on a shared scheduler)."""
        return [f'trampoline-sweep-{tag}-p{t.index}-s{t.seed}' for t in self.tasks()]

    def add(self, n: int, task: Task, result: Mapping[str, Any]) -> Dict[str, Any]:
        """Store the result of task number ``n``; return its row."""
        row: Dict[str, Any] = {'point': task.index}
        for col, key in zip(self.columns, self.keys):
            row[col] = self.grid[task.index][key.key]
        row['seed'] = task.seed
        s = result.get('summary') or {}
        for m in METRICS:
            row[m] = s.get(m)
        row['error'] = result.get('error', '') or ''
        self.rows[n] = row
        return row

    def table(self) -> List[Dict[str, Any]]:
        """Return the finished rows, sorted by point then seed."""
        return sorted(self.rows.values(), key=lambda r: (r['point'], r['seed']))

    @property
    def header(self) -> List[str]:
        return ['point'] + list(self.columns) + ['seed'] + list(METRICS) + ['error']


def _cell(v: Any) -> str:
    if v is None:
        return ''
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (np.floating, np.integer, np.bool_)):
        return _jsonable(v.item())
    return v


def write_results(sweep: Sweep, out_dir: Path, meta: Optional[Mapping[str, Any]] = None
                  ) -> Tuple[Path, Path]:
    """Write ``results.csv`` and ``results.json`` (rows + ``meta``) into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rows = sweep.table()
    csv_path = out_dir / 'results.csv'
    with open(csv_path, 'w', newline='') as f:
        w = csv.writer(f)
        w.writerow(sweep.header)
        for r in rows:
            w.writerow([_cell(r.get(h)) for h in sweep.header])
    json_path = out_dir / 'results.json'
    doc = {'meta': {k: _jsonable(v) for k, v in (meta or {}).items()},
           'keys': [{'key': k.key, 'column': c, 'values': list(k.values)}
                    for k, c in zip(sweep.keys, sweep.columns)],
           'seeds': list(sweep.seeds),
           'rows': [{h: _jsonable(r.get(h)) for h in sweep.header} for r in rows]}
    json_path.write_text(json.dumps(doc, indent=1) + '\n')
    return csv_path, json_path
