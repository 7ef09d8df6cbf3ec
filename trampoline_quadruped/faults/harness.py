"""
The running graph a fault case injects into: the twin or the hardware path, an observer.

Like ``trampoline run`` (cli/run.py) and ``bench`` (cli/bench.py), this is a harness, not a
node: it builds the graph's nodes in this process on one executor spun by a background
thread (``node_names`` minus the ones a case runs as processes of their own, via
``trampoline run``'s own command lines), and an :class:`Observer` that records what the
cases measure: every ``/foot_positions`` (stamp, feet), the IMU stamps and attitude, the
``/joint_states``, and every ``/diagnostics`` status with the wall time it arrived.
"""
import math
import os
from pathlib import Path
import signal
import subprocess
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from ..cli import graph as cli_graph
from ..cli import run as cli_run
from ..core.attitude import quat_to_rpy
from ..core.robot import config_path
from ..ros import cdr
from ..ros.qos import DIAGNOSTICS, FOOT_POSITIONS, IMU, JOINT_STATES, RELIABLE
from ..ros.spin import make_executor, share_sim_clock, Spinner

HOPPING = str(config_path('hopping.yaml'))
HARDWARE = str(config_path('hardware.yaml'))


class CaseFailed(AssertionError):
    """A claim of a fault case did not hold (the message says which and by how much)."""


def check(cond: bool, message: str) -> None:
    """Raise :class:`CaseFailed` with ``message`` unless ``cond``."""
    if not cond:
        raise CaseFailed(message)


class Observer(Node):
    """Record the graph's outputs for the cases (thread-safe appends only)."""

    def __init__(self, **kwargs):
        super().__init__('faults_observer', **kwargs)
        deep = QoSProfile(depth=5000, reliability=QoSReliabilityPolicy.BEST_EFFORT)
        self.feet: List[Tuple[int, int, np.ndarray]] = []   # (wall ns, stamp ns, (4, 3))
        self.imu: List[Tuple[int, int, tuple]] = []          # (wall ns, stamp ns, rpy)
        self.joints: List[Tuple[int, np.ndarray]] = []       # (stamp ns, positions)
        self.diag: List[Tuple[int, str, int, str, Dict[str, str]]] = []
        self.create_subscription(PolygonStamped, FOOT_POSITIONS, self._on_feet,
                                 QoSProfile(depth=5000), raw=True)
        self.create_subscription(Imu, IMU, self._on_imu, deep, raw=True)
        self.create_subscription(JointState, JOINT_STATES, self._on_joints,
                                 QoSProfile(depth=5000), raw=True)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, RELIABLE)

    def _on_feet(self, buf: bytes) -> None:
        sec, nsec, _, xyz = cdr.decode_polygon(buf)
        self.feet.append((time.monotonic_ns(), cdr.stamp_ns(sec, nsec),
                          np.array(xyz, dtype=float).reshape(-1, 3)))

    def _on_imu(self, buf: bytes) -> None:
        try:
            sec, nsec, quat, _, _ = cdr.decode_imu(buf)
            rpy = quat_to_rpy(quat)
        except ValueError:
            sec, nsec, rpy = 0, 0, (math.nan,) * 3
        self.imu.append((time.monotonic_ns(), cdr.stamp_ns(sec, nsec), tuple(rpy)))

    def _on_joints(self, buf: bytes) -> None:
        sec, nsec, _, pos, _, _ = cdr.decode_joint_state(buf)
        self.joints.append((cdr.stamp_ns(sec, nsec), np.array(pos, dtype=float)))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = time.monotonic_ns()
        for s in msg.status:
            level = s.level[0] if isinstance(s.level, bytes) else int(s.level)
            self.diag.append((now, s.name, level, s.message,
                              {kv.key: kv.value for kv in s.values}))

    def statuses(self, node: str, since_ns: int = 0) -> List[Tuple[int, int, str, Dict]]:
        """(wall ns, level, message, values) of ``node``'s statuses since ``since_ns``."""
        return [(t, lv, m, v) for t, n, lv, m, v in list(self.diag)
                if n.split(':')[0] == node and t >= since_ns]


class Graph:
    """
    The graph of ``mode`` ('sim' or 'hardware') in this process, spun by a thread.

    :param params: extra params files after the presets (hopping.yaml; hardware.yaml first
        on the hardware path).
    :param overrides: node -> {parameter: value} on top of the files.
    :param remap: node -> [(from, to)] topic remappings (an injection point: a case
        relays the original topic to the remapped one and can cut or spoil it).
    :param exclude: nodes not built here (the case runs them as processes).
    :param imu_subscribers: lockstep twin: wait for this many /imu/data subscriptions
        before tick 0 (the processes' and the observer's).
    """

    def __init__(self, mode: str = 'sim', params: Sequence[str] = (),
                 overrides: Optional[Dict[str, Dict]] = None,
                 remap: Optional[Dict[str, List[Tuple[str, str]]]] = None,
                 exclude: Sequence[str] = (), imu_subscribers: Optional[int] = None):
        self.mode = mode
        presets = [HOPPING] if mode == 'sim' else [HARDWARE, HOPPING]
        self.files = presets + [str(p) for p in params]
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.nodes: Dict[str, Node] = {}
        self.procs: Dict[str, subprocess.Popen] = {}
        self._logs: list = []                      # the processes' stderr files
        self._stop = threading.Event()
        overrides = overrides or {}
        remap = remap or {}
        args = cli_graph.run_args(mode, None, separate_processes=False)
        names = [n for n in cli_run._node_names(args) if n not in exclude]
        self.run_args = args
        try:
            for name in names:
                mod = __import__(f'trampoline_quadruped.nodes.{name}', fromlist=['x'])
                cls = getattr(mod, cli_run.CLASSES[name])
                values = dict(cli_run._overrides(name, args))
                values.update(overrides.get(name, {}))
                if name == 'sim_bridge':
                    values.pop('max_duration', None)
                    if imu_subscribers is not None:
                        values['min_imu_subscribers'] = imu_subscribers
                cli = ['--ros-args'] + [a for f in self.files for a in ('--params-file', f)]
                for a, b in remap.get(name, []):
                    cli += ['-r', f'{a}:={b}']
                self.nodes[name] = cls(context=self.ctx, cli_args=cli, parameter_overrides=[
                    Parameter(k, value=v) for k, v in values.items()])
            self.observer = Observer(context=self.ctx, parameter_overrides=[
                Parameter('use_sim_time', value=mode == 'sim')])
            share_sim_clock(list(self.nodes.values()) + [self.observer])
            self.executor = make_executor(self.ctx)
            for n in list(self.nodes.values()) + [self.observer]:
                self.executor.add_node(n)
        except Exception:
            self._destroy()
            raise
        self._extra: List[Node] = []
        self._thread = threading.Thread(target=self._spin, name='faults-graph', daemon=True)
        self._thread.start()

    # -- the graph ---------------------------------------------------------------------
    def _spin(self) -> None:
        spinner = Spinner(self.executor, self.observer)
        try:
            while self.ctx.ok() and not self._stop.is_set():
                spinner.spin()
        except Exception as exc:  # noqa: BLE001 - a crash of the graph is a finding
            self.crash = exc
        finally:
            spinner.close()

    crash: Optional[BaseException] = None

    def add_node(self, node: Node) -> Node:
        """Spin another node (a stray publisher, a parameter client) with the graph."""
        self.executor.add_node(node)
        self._extra.append(node)
        return node

    def node(self, name: str) -> Node:
        """Make a helper node on the graph's context, spun with it."""
        return self.add_node(Node(name, context=self.ctx))

    def start_process(self, name: str, extra: Sequence[str] = (), preexec_fn=None,
                      overrides: Optional[Dict] = None) -> subprocess.Popen:
        """Start node ``name`` as its own process, as ``--separate-processes`` does."""
        overrides = dict(overrides or {})
        record = overrides.pop('output', None) if name == 'mcap_recorder' else None
        args = cli_graph.run_args(self.mode, record, separate_processes=True)
        cmd = cli_run._node_cmd(name, self.files, args)
        for k, v in overrides.items():
            cmd += ['-p', f'{k}:={cli_run._ros_arg(v)}']
        cmd += list(extra)
        # Its log to a file, not a pipe: nobody reads a pipe here, and a node that logs
        # more than the pipe holds (64 kB: a slow machine's warnings) blocks in write()
        # and stops answering (the likely cause of a restarted gait generator that "never
        # answered" once in a fresh-clone make test on a slow machine; not confirmed).
        log = tempfile.TemporaryFile()
        self._logs.append(log)
        proc = subprocess.Popen(cmd, start_new_session=True, env=dict(os.environ),
                                stdout=subprocess.DEVNULL, stderr=log,
                                preexec_fn=preexec_fn)
        self.procs[name] = proc
        return proc

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` to process ``name`` and reap it."""
        proc = self.procs.pop(name)
        proc.send_signal(sig)
        proc.wait(10)

    def sim_time_ns(self) -> int:
        """Return the simulated time now (the observer's clock), ns."""
        return self.observer.get_clock().now().nanoseconds

    def wait(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Poll ``cond`` until true or ``timeout_s`` wall seconds passed."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.crash is not None:
                raise CaseFailed(f'the graph crashed: {self.crash!r}')
            if cond():
                return True
            time.sleep(0.01)
        return cond()

    def run_sim(self, seconds: float, timeout_s: Optional[float] = None) -> None:
        """Wait until the twin's time advanced by ``seconds`` (wall timeout generous)."""
        t0 = self.sim_time_ns()
        ok = self.wait(lambda: self.sim_time_ns() - t0 >= seconds * 1e9,
                       timeout_s or 30.0 + 20.0 * seconds)
        check(ok, f'the twin did not advance {seconds} s (at {self.sim_time_ns() * 1e-9:.2f})')

    def call_trigger(self, service: str, timeout_s: float = 10.0):
        """Call a std_srvs/Trigger service; its response."""
        from std_srvs.srv import Trigger
        helper = getattr(self, '_srv_node', None) or self.node('faults_client')
        self._srv_node = helper
        cli = helper.create_client(Trigger, service)
        check(cli.wait_for_service(timeout_sec=timeout_s), f'{service} not available')
        fut = cli.call_async(Trigger.Request())
        check(self.wait(fut.done, timeout_s), f'{service} did not answer')
        return fut.result()

    def latched(self) -> bool:
        mux = self.nodes.get('foot_mux')
        return bool(mux is not None and mux.core.latched)

    def close(self) -> None:
        """Stop the processes and the spin thread, destroy every node."""
        for name in list(self.procs):
            proc = self.procs.pop(name)
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5)
        for log in self._logs:
            log.close()
        self._logs.clear()
        self._stop.set()
        self._thread.join(10)
        self._destroy()

    def _destroy(self) -> None:
        for node in list(getattr(self, 'nodes', {}).values()):
            close = getattr(node, 'close', None)
            if close is not None:
                try:
                    close()
                except Exception:  # noqa: BLE001 - keep closing the rest
                    pass
        executor = getattr(self, 'executor', None)
        if executor is not None:
            executor.shutdown()
        for node in (list(getattr(self, 'nodes', {}).values()) + getattr(self, '_extra', [])
                     + ([self.observer] if hasattr(self, 'observer') else [])):
            try:
                node.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown(context=self.ctx)

    def __enter__(self) -> 'Graph':
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_yaml(path: Path, sections: Dict[str, Dict]) -> str:
    """Write a ROS params file: {node or '/**': {name: value}}; its path."""
    lines = []
    for node, values in sections.items():
        body = ', '.join(f'{k}: {_yaml(v)}' for k, v in values.items())
        lines.append(f'{node}:\n  ros__parameters: {{{body}}}')
    Path(path).write_text('\n'.join(lines) + '\n')
    return str(path)


def _yaml(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def is_stance(feet: np.ndarray, stance: np.ndarray, tol: float = 1e-6) -> bool:
    """Tell whether a (4, 3) command is the safe stance (Point32: float32 on the wire)."""
    return feet.shape == stance.shape and bool(np.all(np.abs(feet - stance) <= tol))
