"""The package as users install it: ament_python metadata, colcon build, installed executables."""
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
NODES = ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux',
         'teleop_keyboard', 'sim_bridge', 'imu_driver', 'foot_switch_driver',
         'servo_bus_driver', 'mcap_recorder', 'state_publisher', 'foxglove_server')


def test_package_xml_format3_declares_ros_dependencies():
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'trampoline_quadruped'
    assert root.find('export/build_type').text == 'ament_python'
    deps = {e.text for e in root.iter() if e.tag.endswith('depend')}
    for dep in ('rclpy', 'sensor_msgs', 'geometry_msgs', 'nav_msgs', 'std_msgs', 'std_srvs',
                'diagnostic_msgs', 'rosgraph_msgs', 'python3-numpy', 'python3-serial',
                'python3-yaml'):
        assert dep in deps, dep


def test_setup_cfg_script_dirs_and_resource_marker():
    text = (ROOT / 'setup.cfg').read_text()
    assert 'script_dir=$base/lib/trampoline_quadruped' in text
    assert 'install_scripts=$base/lib/trampoline_quadruped' in text
    assert (ROOT / 'resource' / 'trampoline_quadruped').is_file()


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory):
    colcon = VENV_BIN / 'colcon'
    assert colcon.is_file(), 'colcon-common-extensions is a test dependency'
    ws = tmp_path_factory.mktemp('ws')
    src = ws / 'src' / 'trampoline_quadruped'
    files = subprocess.run(['git', 'ls-files', '--cached', '--others', '--exclude-standard'],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    env = dict(os.environ, PATH=f'{VENV_BIN}:{os.environ["PATH"]}')
    r = subprocess.run([str(colcon), 'build', '--packages-select', 'trampoline_quadruped'],
                       cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    return ws / 'install' / 'trampoline_quadruped'


def test_colcon_build_installs_every_executable_and_config(colcon_install):
    lib = colcon_install / 'lib' / 'trampoline_quadruped'
    for name in NODES + ('trampoline',):
        assert (lib / name).is_file(), name
    share = colcon_install / 'share' / 'trampoline_quadruped'
    assert (share / 'package.xml').is_file()
    for cfg in ('hopping.yaml', 'bounding.yaml', 'robot.yaml', 'fastdds_localhost.xml'):
        assert (share / 'config' / cfg).is_file()
    for f in ('launch/sim.launch.py', 'launch/robot.launch.py', 'foxglove/trampoline.json'):
        assert (share / f).is_file(), f
    marker = colcon_install / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / 'trampoline_quadruped').is_file()


def test_installed_node_starts_uses_installed_config_and_stops_on_sigint(colcon_install):
    site = next(colcon_install.glob('lib/python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=str(site),
               AMENT_PREFIX_PATH=f'{colcon_install}:{os.environ.get("AMENT_PREFIX_PATH", "")}')
    exe = colcon_install / 'lib' / 'trampoline_quadruped' / 'gait_generator'
    share_cfg = colcon_install / 'share' / 'trampoline_quadruped' / 'config'
    probe = subprocess.run(
        [sys.executable, '-c', 'import trampoline_quadruped.core.robot as r; '
         'print(r.__file__); print(r.config_dir())'],
        env=env, capture_output=True, text=True, timeout=60, cwd='/')
    assert str(site) in probe.stdout and str(share_cfg) in probe.stdout, probe
    p = subprocess.Popen([str(exe), '--ros-args', '--params-file',
                          str(share_cfg / 'hopping.yaml')], env=env, cwd='/',
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(3.0)
    assert p.poll() is None, p.communicate()[0]
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=20)
    assert p.returncode == 0, out
