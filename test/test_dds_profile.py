"""
The shipped Fast DDS profile: when it applies, and that it keeps shared memory out of the graph.

Without it, under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, every process maps the others'
Fast DDS shared-memory ports (``/dev/shm/fastrtps_port*``), and opening one can hold every
publisher of the process for 333 ms (docs/PERFORMANCE.md). With it, none is mapped and the
messages still arrive.
"""
import os
from pathlib import Path
import subprocess
import sys

import pytest

from trampoline_quadruped.ros import dds_profile

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
SHIPPED = str(ROOT / 'config' / 'fastdds_localhost.xml')

# A publisher or subscriber of std_msgs/String that takes its profile from dds_profile and
# prints what it received and how many Fast DDS shared-memory ports it has mapped.
PEER = r"""
import sys, time
from trampoline_quadruped.ros import dds_profile
dds_profile.apply()
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node('dds_profile_' + sys.argv[1])
got = []
if sys.argv[1] == 'pub':
    pub = node.create_publisher(String, 'dds_profile_test', 10)

    def send():
        pub.publish(String(data='x'))
        if pub.get_subscription_count():
            got.append(1)                 # sent while the subscriber was there
    node.create_timer(0.01, send)
else:
    node.create_subscription(String, 'dds_profile_test', got.append, 10)
def done():
    if sys.argv[1] == 'pub':                  # until the subscriber had 50 and left
        return len(got) >= 50 and not pub.get_subscription_count()
    return len(got) >= 50


end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end and not done():
    rclpy.spin_once(node, timeout_sec=0.05)
maps = open('/proc/self/maps').read().count('fastrtps_port')
node.destroy_node()
rclpy.shutdown()
print(len(got), maps, flush=True)
"""


def _localhost(**extra):
    env = {k: v for k, v in os.environ.items()
           if k not in (dds_profile.PROFILE_VAR, dds_profile.MARK_VAR, dds_profile.CHOICE_VAR,
                        'ROS_LOCALHOST_ONLY')}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.update(extra)
    return env


def test_shipped_profile_applies_under_localhost_with_fast_dds():
    env = _localhost()
    assert dds_profile.apply(env) == SHIPPED
    assert env[dds_profile.PROFILE_VAR] == SHIPPED == env[dds_profile.MARK_VAR]
    # a second call (a child process inheriting it) keeps the same file
    assert dds_profile.apply(env) == SHIPPED
    for extra in ({'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'},
                  {'TRAMPOLINE_DDS_PROFILE': 'on'},
                  # rcl takes a value it does not know as localhost, and so does this
                  {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'subnet'},
                  # the deprecated variable is still honoured over the range by rcl
                  {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_LOCALHOST_ONLY': '1'},
                  {'ROS_AUTOMATIC_DISCOVERY_RANGE': '', 'ROS_LOCALHOST_ONLY': '1'},
                  # Fast DDS 2.14 does not read the Fast DDS 3 name: it is not a profile
                  {'FASTDDS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}):
        assert dds_profile.apply(_localhost(**extra)) == SHIPPED, extra


@pytest.mark.parametrize('extra, why', [
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}, "the user's profile"),
    ({'TRAMPOLINE_DDS_PROFILE': 'off'}, 'Fast DDS defaults'),
    ({'TRAMPOLINE_DDS_PROFILE': 'OFF'}, 'Fast DDS defaults'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'not Fast DDS'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'not localhost'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, 'not localhost'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, 'not localhost'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': ''}, 'not localhost'),
])
def test_profile_left_alone_where_it_does_not_fit(extra, why):
    env = _localhost(**extra)
    before = dict(env)
    path, reason = dds_profile.choose(env)
    assert path is None and why in reason
    dds_profile.apply(env)
    assert env == before                      # nothing set or changed


def test_a_child_decides_again_and_a_users_profile_is_never_touched():
    parent = _localhost()
    dds_profile.apply(parent)
    for extra in ({'TRAMPOLINE_DDS_PROFILE': 'off'},
                  {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}):
        child = dict(parent, **extra)
        assert dds_profile.apply(child) is None, extra
        assert dds_profile.PROFILE_VAR not in child and dds_profile.MARK_VAR not in child
    # a user's own profile, set after the parent's: theirs stays, whatever the child says
    child = dict(parent, FASTRTPS_DEFAULT_PROFILES_FILE='/my/profile.xml',
                 TRAMPOLINE_DDS_PROFILE='off')
    assert dds_profile.apply(child) == '/my/profile.xml'
    assert child[dds_profile.PROFILE_VAR] == '/my/profile.xml'


def test_a_bad_choice_is_a_clear_error_and_a_missing_profile_a_warning(tmp_path, monkeypatch,
                                                                       capsys):
    with pytest.raises(ValueError, match='TRAMPOLINE_DDS_PROFILE=/some/file.xml: use off'):
        dds_profile.apply(_localhost(TRAMPOLINE_DDS_PROFILE='/some/file.xml'))
    # a config directory of the user's own without the XML: the shipped one is still found
    (tmp_path / 'robot.yaml').write_text((ROOT / 'config' / 'robot.yaml').read_text())
    mine = _localhost(TRAMPOLINE_CONFIG_DIR=str(tmp_path))
    monkeypatch.setattr(os, 'environ', mine)
    assert dds_profile.apply() == SHIPPED
    # not installed at all: Fast DDS's defaults, said once, and the program goes on
    mine = _localhost()
    monkeypatch.setattr(os, 'environ', mine)
    monkeypatch.setattr(dds_profile, 'shipped_profile', lambda: None)
    assert dds_profile.apply_or_report('prog') is True
    assert dds_profile.PROFILE_VAR not in mine
    assert 'prog: warning: fastdds_localhost.xml is not installed' in capsys.readouterr().err


def test_a_bad_choice_stops_a_node_and_trampoline_with_one_line():
    env = _localhost(TRAMPOLINE_DDS_PROFILE='yes')
    for cmd in ([str(BIN / 'gait_generator')],
                [str(BIN / 'trampoline'), 'run', '--mode', 'sim', '--duration', '1']):
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (cmd, r.stdout, r.stderr)
        assert 'error: TRAMPOLINE_DDS_PROFILE=yes' in r.stderr
        assert 'Traceback' not in r.stderr


def _peers(env, seconds=20.0):
    sub = subprocess.Popen([sys.executable, '-c', PEER, 'sub', str(seconds)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, '-c', PEER, 'pub', str(seconds)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = {}
    for name, p in (('sub', sub), ('pub', pub)):
        o, e = p.communicate(timeout=seconds + 60)
        assert p.returncode == 0, (name, o, e)
        out[name] = tuple(int(x) for x in o.split()[-2:])
    return out


def test_with_the_profile_no_process_maps_another_ones_shared_memory():
    on = _peers(_localhost())
    assert on['sub'][0] >= 50                  # the messages arrive (over UDP loopback)
    assert on['sub'][1] == 0 and on['pub'][1] == 0, on
    # Fast DDS's defaults: the same two processes map each other's ports, so the check above
    # can fail
    off = _peers(_localhost(TRAMPOLINE_DDS_PROFILE='off'))
    assert off['sub'][0] >= 50
    assert off['sub'][1] > 0 and off['pub'][1] > 0, off
