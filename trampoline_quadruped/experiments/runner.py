"""
Run experiments through the node graph, one subprocess per run, and write the manifests.

Each run is ``trampoline run --mode sim`` in lockstep with the recorder, its command
windows in ``sim_bridge``'s ``cmd_schedule`` (the twin publishes ``/cmd_vel`` in the tick, so
the same seed gives the same run, commands included): a fresh
interpreter and DDS participant per run, so no state (a stale participant, a latched
safe stance, a leaked executor) carries from one run to the next, and a run that hangs or
crashes is killed and reported without taking the rest down. The cost is about 3 s of
start-up per run. The child inherits the environment (``PYTHONPATH``,
``ROS_AUTOMATIC_DISCOVERY_RANGE``, ``ROS_DOMAIN_ID``).

Per experiment ``DIR`` holds ``manifest.json``::

    {"experiment": NAME, "runs": [{"bag": "bags/<label>_s<seed>.mcap", "seed": 0,
      "params": {"k_py": 0.0}, "label": ..., "preset": ..., "duration_s": ...,
      "settle_s": ..., "commands": [...], "tags": {...}, "summary": ..., "log": ...,
      "returncode": 0, "wall_s": ...}, ...]}

Paths are relative to ``DIR``. ``params/<label>_s<seed>.yaml`` is the overrides file the
run was given (after the preset), ``logs/`` the run's output.
"""
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Callable, Dict, List, Optional

import yaml

from .catalog import RunSpec
from ..core import params as core_params
from ..core.command_schedule import format_cmd_schedule
from ..core.robot import config_path

#: the nodes `trampoline run --mode sim --record` starts (overrides may address these)
GRAPH_NODES = ('sim_bridge', 'state_publisher', 'gait_generator', 'balance_generator',
               'motion_generator', 'foot_mux', 'mcap_recorder')
MANIFEST = 'manifest.json'


def params_sections(params: Dict[str, object], seed: Optional[int] = None
                    ) -> Dict[str, Dict[str, dict]]:
    """
    Turn overrides into a ROS params file body (``{node: {'ros__parameters': {...}}}``).

    A bare name goes to every graph node that declares it (``k_py`` -> balance_generator;
    ``gait`` -> the three generators), ``node.name`` to that node. ``seed`` is
    ``sim_bridge``'s.

    :raises ValueError: a name no graph node declares, or an unknown node.
    """
    out: Dict[str, Dict[str, dict]] = {}

    def put(node, name, value):
        out.setdefault(node, {'ros__parameters': {}})['ros__parameters'][name] = value

    for key, value in params.items():
        if isinstance(value, int) and not isinstance(value, bool):
            spec_kinds = {core_params.specs_for(n)[key.split('.')[-1]].kind
                          for n in GRAPH_NODES
                          if key.split('.')[-1] in core_params.specs_for(n)}
            if spec_kinds == {'double'}:
                value = float(value)           # rclpy refuses an int for a double
        if '.' in key:
            node, name = key.split('.', 1)
            if node not in GRAPH_NODES:
                raise ValueError(f'override {key!r}: {node!r} is not a node of the sim graph '
                                 f'({", ".join(GRAPH_NODES)})')
            if name not in core_params.specs_for(node):
                raise ValueError(f'override {key!r}: {node} has no parameter {name!r}')
            put(node, name, value)
            continue
        owners = [n for n in GRAPH_NODES if key in core_params.specs_for(n)]
        if not owners:
            raise ValueError(f'override {key!r}: no node of the sim graph declares it')
        for node in owners:
            put(node, key, value)
    if seed is not None:
        put('sim_bridge', 'seed', int(seed))
    return out


def run_stem(spec: RunSpec) -> str:
    """File stem of one run: ``<label>_s<seed>``."""
    return f'{spec.label}_s{spec.seed}'


def _entry(spec: RunSpec) -> dict:
    d = spec.to_json()
    stem = run_stem(spec)
    d.update(bag=f'bags/{stem}.mcap', summary=f'summaries/{stem}.json',
             log=f'logs/{stem}.log', params_file=f'params/{stem}.yaml')
    return d


def run_one(spec: RunSpec, out_dir: Path, timeout_s: Optional[float] = None) -> dict:
    """
    Run one spec through the graph into ``out_dir``; return its manifest entry.

    The bag is replaced if it exists. ``returncode`` is the child's (None on a timeout).
    """
    out_dir = Path(out_dir)
    entry = _entry(spec)
    for sub in ('bags', 'summaries', 'logs', 'params'):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
    pfile = out_dir / entry['params_file']
    body = params_sections(spec.params, spec.seed)
    if spec.commands:
        body.setdefault('sim_bridge', {'ros__parameters': {}})['ros__parameters'][
            'cmd_schedule'] = format_cmd_schedule(spec.commands)
    pfile.write_text(yaml.safe_dump(body, default_flow_style=False))
    core_params.validate_files([str(pfile)])
    bag = out_dir / entry['bag']
    if bag.exists():
        bag.unlink()
    cmd = [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run', '--mode', 'sim',
           '--quiet', '--params', str(config_path(spec.preset)), '--params', str(pfile),
           '--duration', repr(float(spec.duration_s)), '--settle', repr(float(spec.settle_s)),
           '--record', str(bag), '--summary-json', str(out_dir / entry['summary'])]
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    timeout = timeout_s if timeout_s is not None else 60.0 + 10.0 * spec.duration_s
    t0 = time.monotonic()
    with open(out_dir / entry['log'], 'w') as log:
        log.write(' '.join(cmd) + '\n')
        log.flush()
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True)
        try:
            entry['returncode'] = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            entry['returncode'] = None
    entry['wall_s'] = round(time.monotonic() - t0, 2)
    return entry


def write_manifest(out_dir: Path, name: str, entries: List[dict]) -> Path:
    """Write ``out_dir/manifest.json`` (``experiment``, ``runs``); return its path."""
    path = Path(out_dir) / MANIFEST
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({'experiment': name, 'runs': entries}, indent=2))
    return path


def read_manifest(out_dir: Path) -> dict:
    """Read ``out_dir/manifest.json``; bag paths made absolute under ``bag_path``."""
    path = Path(out_dir) / MANIFEST
    m = json.loads(path.read_text())
    for r in m['runs']:
        r['bag_path'] = str((path.parent / r['bag']).resolve())
    return m


def run_experiment(name: str, specs: List[RunSpec], out_dir: Path,
                   progress: Optional[Callable[[RunSpec, dict], None]] = None) -> Path:
    """
    Run every spec of one experiment into ``out_dir``, writing the manifest after each run.

    :param progress: called after each run with its spec and manifest entry, before the
        manifest is written (it may add to the entry, e.g. ``metrics``).
    :returns: the manifest path.
    """
    out_dir = Path(out_dir)
    entries: List[dict] = []
    path = write_manifest(out_dir, name, entries)
    for spec in specs:
        entries.append(run_one(spec, out_dir))
        if progress is not None:
            progress(spec, entries[-1])      # may add to the entry (the metrics)
        path = write_manifest(out_dir, name, entries)
    return path
