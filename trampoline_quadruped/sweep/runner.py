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
import os
from pathlib import Path
import subprocess
import sys
import tempfile
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import yaml

from .grid import column_names, points, split_point, SweptKey
from ..analysis.metrics import compute_metrics
from ..core.robot import RobotConfig
from ..sim import closed_loop
from ..sim.config import set_twin_values, sim_config_from_doc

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


# -- through the node graph (`trampoline sweep --graph`) -------------------------------------
#: ROS domains of graph runs: GRAPH_DOMAIN_BASE + the worker's index (mod 100, from 1)
GRAPH_DOMAIN_BASE = 40


def graph_domain(base: int = GRAPH_DOMAIN_BASE) -> int:
    """
    Return the ROS_DOMAIN_ID of this worker's graph runs (one per worker process).

    A local cluster names its workers 0..N-1; another worker uses its process id. With
    ``LOCALHOST`` discovery only the workers of one machine could hear each other, and each
    runs one task at a time, so one domain per worker keeps concurrent graphs apart.
    """
    try:
        from distributed import get_worker
        name = get_worker().name
        index = int(name) if str(name).lstrip('-').isdigit() else os.getpid()
    except (ImportError, ValueError):
        index = os.getpid()
    return 1 + (int(base) + index) % 100


def run_graph_task(task: Task, robot_path: Optional[str] = None,
                   domain_base: int = GRAPH_DOMAIN_BASE) -> Dict[str, Any]:
    """
    Run one task through the full node graph: ``trampoline run --mode sim`` in a subprocess.

    The point's controller parameters go in a params file, its twin values in a sim.yaml
    (``sim_bridge`` ``sim_config``) with the seed; ``ROS_DOMAIN_ID`` is the worker's own
    (:func:`graph_domain`) and discovery ``LOCALHOST``. The summary is the run's
    ``--summary-json`` (metrics after ``metrics_from_s``; ``tipped`` over the whole run).
    Pushes and kicks do not exist in the graph (the caller refuses them).
    """
    try:
        doc = set_twin_values(task.sim_doc, task.sim_values)
        sim_config_from_doc(doc, 'sim config')
        with tempfile.TemporaryDirectory(prefix='trampoline_graph_') as tmp:
            tmp = Path(tmp)
            (tmp / 'sim.yaml').write_text(yaml.safe_dump(doc, sort_keys=False))
            sections = {node: {'ros__parameters': dict(values)}
                        for node, values in task.params.items()}
            bridge = {'sim_config': str(tmp / 'sim.yaml'), 'seed': int(task.seed)}
            if robot_path:
                bridge['robot_config'] = str(robot_path)
                for sec in sections.values():
                    sec['ros__parameters']['robot_config'] = str(robot_path)
            for sec in sections.values():
                sec['ros__parameters'].pop('use_sim_time', None)
            sections['sim_bridge'] = {'ros__parameters': bridge}
            (tmp / 'params.yaml').write_text(yaml.safe_dump(sections, sort_keys=False))
            env = dict(os.environ, ROS_DOMAIN_ID=str(graph_domain(domain_base)),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
            cmd = [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run', '--mode',
                   'sim', '--params', str(tmp / 'params.yaml'), '--duration',
                   repr(float(task.duration_s)), '--settle', repr(float(task.metrics_from_s)),
                   '--summary-json', str(tmp / 'summary.json'), '--quiet']
            r = subprocess.run(cmd, env=env, capture_output=True, text=True,
                               timeout=120 + 20 * task.duration_s)
            out = tmp / 'summary.json'
            if not out.is_file():
                last = (r.stderr.strip().splitlines() or [f'exit {r.returncode}'])[-1]
                return {'summary': {}, 'error': f'graph run failed: {last}'}
            s = json.loads(out.read_text())
        summary = {k: (float('nan') if s.get(k) is None and k in _FLOAT_METRICS
                       else s.get(k)) for k in METRICS}
        return {'summary': summary, 'error': ''}
    except Exception as exc:  # noqa: B902 - every failure of a run becomes its row
        text = str(exc).splitlines()[0] if str(exc) else ''
        return {'summary': {}, 'error': f'{type(exc).__name__}: {text}'}


_FLOAT_METRICS = tuple(
    k for k, v in compute_metrics(np.arange(3) * 0.005, np.zeros((3, 4), bool),
                                  np.zeros((3, 3))).items() if isinstance(v, float))
