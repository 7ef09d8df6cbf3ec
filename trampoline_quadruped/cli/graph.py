"""
The node graph as one list, for ``trampoline run`` and the launch files (so they cannot drift).

``trampoline run`` starts :func:`node_names` in one process (or one per node); the launch
files ``launch/sim.launch.py`` and ``launch/robot.launch.py`` turn :func:`launch_entries`
into ``launch_ros`` Node actions, with the same parameter files and the same per-node
overrides (:func:`node_overrides`, which asks ``trampoline run``'s own ``_overrides``).
``foxglove_server`` runs beside the graph in a process of its own
(:func:`start_foxglove`), so serving a viewer never holds the controller's interpreter.
"""
import argparse
from pathlib import Path
import signal
import subprocess
import sys
from typing import Dict, List, Optional, Sequence

from . import run as _run
from ..core.robot import config_path

#: The controller and the drivers per mode: ``trampoline run``'s own lists.
CONTROLLER = _run.CONTROLLER
DRIVERS = _run.DRIVERS
#: The robot model and its transforms (robot_state_publisher's role), in both modes.
MODEL = ('state_publisher',)
RECORDER = 'mcap_recorder'
FOXGLOVE = 'foxglove_server'
#: node -> class name in trampoline_quadruped.nodes.<node>
CLASSES = {**_run.CLASSES, 'state_publisher': 'StatePublisher',
           'foxglove_server': 'FoxgloveServer'}
#: nodes that subscribe /imu/data (the twin waits for them before tick 0 in lockstep)
IMU_SUBSCRIBERS = ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux',
                   'state_publisher', 'mcap_recorder')
#: the presets each launch file uses when given no ``params``
DEFAULT_PARAMS = {'sim': ('hopping.yaml',), 'hardware': ('hardware.yaml', 'hopping.yaml')}
DEFAULT_FOXGLOVE_PORT = 8765


def node_names(mode: str, record: bool) -> List[str]:
    """Return the nodes of the graph: drivers, model, controller (+ the recorder)."""
    if mode not in DRIVERS:
        raise ValueError(f'mode must be one of {", ".join(DRIVERS)}, got {mode!r}')
    names = list(DRIVERS[mode]) + list(MODEL) + list(CONTROLLER)
    if record:
        names.append(RECORDER)
    return names


def run_args(mode: str, record: Optional[str] = None,
             separate_processes: bool = True) -> argparse.Namespace:
    """Return the arguments ``trampoline run`` would have, every option at its default."""
    parser = argparse.ArgumentParser(prog='trampoline')
    _run.register(parser.add_subparsers())
    argv = ['run', '--mode', mode] + (['--record', record] if record else [])
    return parser.parse_args(argv + (['--separate-processes'] if separate_processes else []))


def node_overrides(name: str, mode: str, record: Optional[str] = None,
                   separate_processes: bool = True) -> Dict[str, object]:
    """
    Parameters set on top of the params files: ``trampoline run``'s, for one node.

    :param record: the bag path (``x.mcap`` or ``dir/``), or None for no recorder.
    """
    out = dict(_run._overrides(name, run_args(mode, record, separate_processes)))
    if name == 'sim_bridge' and separate_processes:
        # The processes of a launch have no `trampoline run` monitor: wait for the ones here.
        out['min_imu_subscribers'] = sum(
            1 for n in node_names(mode, bool(record)) if n in IMU_SUBSCRIBERS)
    return out


def default_params(mode: str) -> List[str]:
    """Return the shipped presets a launch uses by default (installed share/.../config)."""
    return [str(config_path(name)) for name in DEFAULT_PARAMS[mode]]


def launch_entries(mode: str, params: Sequence[str], record: Optional[str] = None,
                   foxglove_port: Optional[int] = None) -> List[dict]:
    """
    Return what a launch file starts: per node, the kwargs of ``launch_ros.actions.Node``.

    :param params: params YAML files, later ones overriding earlier ones (checked here
        against the spec tables, as ``trampoline run`` checks them).
    :param foxglove_port: also start ``foxglove_server`` on this port.
    :raises ValueError: an unknown mode, a missing or invalid params file.
    """
    from ..core import params as core_params
    files = []
    for f in params:
        path = Path(f).expanduser()
        if not path.is_file():
            raise ValueError(f'params file {f}: no such file')
        files.append(str(path.resolve()))
    core_params.validate_files(files)
    names = node_names(mode, bool(record))
    if foxglove_port is not None:
        names.append(FOXGLOVE)
    entries = []
    for name in names:
        overrides = node_overrides(name, mode, record)
        if name == FOXGLOVE:
            overrides.update(port=int(foxglove_port))
            if mode == 'sim':
                overrides['use_sim_time'] = True
        entries.append({'package': 'trampoline_quadruped', 'executable': name, 'name': name,
                        'output': 'screen', 'parameters': [*files, overrides]})
    return entries


# -- `trampoline run --foxglove [PORT]` -------------------------------------------------
def add_foxglove_argument(parser) -> None:
    """Add ``--foxglove [PORT]`` to ``trampoline run``."""
    parser.add_argument('--foxglove', nargs='?', type=int, const=DEFAULT_FOXGLOVE_PORT,
                        default=None, metavar='PORT',
                        help='serve the graph to Foxglove on ws://127.0.0.1:PORT '
                        f'(default {DEFAULT_FOXGLOVE_PORT}; foxglove/trampoline.json is the '
                        'layout), in a process of its own')


def foxglove_command(mode: str, files: Sequence[str], port: int) -> List[str]:
    """Return the command line of the ``foxglove_server`` process."""
    if not 0 <= int(port) <= 65535:
        raise ValueError(f'--foxglove port must be 0..65535, got {port}')
    cmd = [sys.executable, '-m', f'trampoline_quadruped.nodes.{FOXGLOVE}', '--ros-args',
           '-r', f'__node:={FOXGLOVE}']
    for f in files:
        cmd += ['--params-file', str(f)]
    cmd += ['-p', f'port:={int(port)}']
    if mode == 'sim':
        cmd += ['-p', 'use_sim_time:=true']
    return cmd


def start_foxglove(args, files: Sequence[str]) -> Optional[subprocess.Popen]:
    """Start ``foxglove_server`` for ``trampoline run`` when ``--foxglove`` was given."""
    port = getattr(args, 'foxglove', None)
    if port is None:
        return None
    return subprocess.Popen(foxglove_command(args.mode, files, port), start_new_session=True)


def stop_foxglove(proc: Optional[subprocess.Popen], timeout_s: float = 10.0) -> None:
    """SIGINT the server process, then SIGKILL it if it hangs."""
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=timeout_s)
