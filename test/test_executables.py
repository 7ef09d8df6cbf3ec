"""Every node executable starts from the venv, survives a missing device, and ends on Ctrl-C."""
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
HOPPING = str(ROOT / 'config' / 'hopping.yaml')


def _native_stacks(pid: int) -> str:
    """Every thread's C stack of a hung process (gdb), so a hang in the middleware shows."""
    gdb = shutil.which('gdb')
    if gdb is None:
        return '(no gdb on PATH)'
    try:
        r = subprocess.run([gdb, '-p', str(pid), '-batch', '-ex', 'thread apply all bt 30'],
                           capture_output=True, text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return '(gdb timed out)'
    return (r.stdout + r.stderr)[-20000:]


def test_each_node_starts_and_stops_on_sigint_and_sigterm(tmp_path, ros_context):
    missing = str(tmp_path / 'no-such-device')
    nodes = {
        'gait_generator': ['--params-file', HOPPING],
        'balance_generator': ['--params-file', HOPPING],
        'motion_generator': ['--params-file', HOPPING],
        'foot_mux': ['--params-file', HOPPING],
        'sim_bridge': [],
        'mcap_recorder': ['-p', f'output:={tmp_path / "bag.mcap"}'],
        # A missing device is reported (ERROR on /diagnostics, retries), never a crash.
        'imu_driver': ['-p', f'port:={missing}'],
        'foot_switch_driver': ['-p', f'port:={missing}'],
        'servo_bus_driver': ['-p', f'port:={missing}'],
    }
    procs = {}
    for i, (name, args) in enumerate(nodes.items()):
        procs[name] = subprocess.Popen(
            [str(BIN / name), '--ros-args', *args], cwd=tmp_path, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, env=dict(os.environ))
    observer = Node('executables_observer', context=ros_context)
    try:
        # Up = visible in the ROS graph (imports and start-up can be slow on a busy machine).
        end = time.monotonic() + 90.0
        while time.monotonic() < end:
            if set(nodes) <= set(observer.get_node_names()):
                break
            time.sleep(0.2)
        assert set(nodes) <= set(observer.get_node_names()), observer.get_node_names()
        time.sleep(2.0)
        for name, p in procs.items():
            assert p.poll() is None, f'{name} exited early:\n{p.communicate()[0]}'
        for i, (name, p) in enumerate(procs.items()):
            p.send_signal(signal.SIGINT if i % 2 == 0 else signal.SIGTERM)
        for name, p in procs.items():
            try:
                out, _ = p.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGUSR1)          # its threads' stacks (faulthandler)
                time.sleep(2.0)
                native = _native_stacks(p.pid)
                p.kill()
                out, _ = p.communicate(timeout=10)
                raise AssertionError(f'{name} did not stop within 20 s of the signal; its '
                                     f'output and Python stacks:\n{out[-6000:]}\n'
                                     f'native stacks:\n{native}') from None
            assert p.returncode == 0, f'{name} exit {p.returncode}:\n{out}'
            assert 'Traceback' not in out, f'{name}:\n{out}'
    finally:
        observer.destroy_node()
        for p in procs.values():
            if p.poll() is None:
                p.kill()


def test_bad_parameter_file_is_one_line_error_not_a_traceback(tmp_path):
    for text, node in (('balance_generator:\n  ros__parameters: {k_py: 9.0}\n',
                        'balance_generator'),
                       ('gait_generator:\n  ros__parameters: {period: 2}\n',
                        'gait_generator'),
                       ('gait_generator:\n  ros__parameters: {gait: trot}\n',
                        'gait_generator')):
        f = tmp_path / 'bad.yaml'
        f.write_text(text)
        r = subprocess.run([str(BIN / node), '--ros-args', '--params-file', str(f)],
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, r.stdout + r.stderr
        assert r.stderr.startswith('error: ') and 'Traceback' not in r.stderr, r.stderr


def test_sigusr1_prints_the_python_stacks_and_the_node_runs_on(tmp_path, ros_context):
    p = subprocess.Popen([str(BIN / 'gait_generator'), '--ros-args', '--params-file', HOPPING],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         text=True, env=dict(os.environ))
    observer = Node('executables_usr1_observer', context=ros_context)
    try:
        end = time.monotonic() + 60.0
        while time.monotonic() < end and 'gait_generator' not in observer.get_node_names():
            time.sleep(0.2)
        assert 'gait_generator' in observer.get_node_names()
        p.send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        assert p.poll() is None                      # still running
        p.send_signal(signal.SIGINT)
        out, _ = p.communicate(timeout=20)
        assert p.returncode == 0, out
        assert 'most recent call first' in out and 'in run_node' in out, out
    finally:
        observer.destroy_node()
        if p.poll() is None:
            p.kill()
