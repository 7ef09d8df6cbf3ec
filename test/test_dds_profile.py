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
print(len(got), maps, flush=True)
"""


def _localhost(**extra):
    env = {k: v for k, v in os.environ.items() if k not in dds_profile.PROFILE_VARS
           and k != dds_profile.CHOICE_VAR}
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.update(extra)
    return env


def test_shipped_profile_applies_under_localhost_with_fast_dds():
    env = _localhost()
    assert dds_profile.apply(env) == SHIPPED
    assert env[dds_profile.PROFILE_VAR] == SHIPPED
    # a second call (a child process inheriting it) keeps the same file
    assert dds_profile.apply(env) == SHIPPED
    env = _localhost(RMW_IMPLEMENTATION='rmw_fastrtps_dynamic_cpp')
    assert dds_profile.apply(env) == SHIPPED


@pytest.mark.parametrize('extra, why', [
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}, "the user's profile"),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/my/profile.xml'}, "the user's profile"),
    ({'TRAMPOLINE_DDS_PROFILE': 'off'}, 'Fast DDS defaults'),
    ({'TRAMPOLINE_DDS_PROFILE': 'OFF'}, 'Fast DDS defaults'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'not Fast DDS'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'not LOCALHOST'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': ''}, 'not LOCALHOST'),
])
def test_profile_left_alone_where_it_does_not_fit(extra, why):
    env = _localhost(**extra)
    before = dict(env)
    path, reason = dds_profile.choose(env)
    assert path is None and why in reason
    dds_profile.apply(env)
    assert env == before                      # nothing set or changed


def test_deprecated_localhost_only_counts_as_localhost():
    env = _localhost(ROS_AUTOMATIC_DISCOVERY_RANGE='', ROS_LOCALHOST_ONLY='1')
    assert dds_profile.choose(env)[0] == SHIPPED


def test_named_profile_used_and_a_missing_one_is_a_clear_error(tmp_path):
    mine = tmp_path / 'mine.xml'
    mine.write_text(Path(SHIPPED).read_text())
    env = _localhost(TRAMPOLINE_DDS_PROFILE=str(mine))
    assert dds_profile.apply(env) == str(mine)
    env = _localhost(TRAMPOLINE_DDS_PROFILE=str(tmp_path / 'none.xml'))
    with pytest.raises(FileNotFoundError, match='TRAMPOLINE_DDS_PROFILE=.*none.xml'):
        dds_profile.apply(env)


def test_a_missing_named_profile_stops_a_node_with_one_line(tmp_path):
    env = _localhost(TRAMPOLINE_DDS_PROFILE=str(tmp_path / 'none.xml'))
    for cmd in ([str(BIN / 'gait_generator')],
                [str(BIN / 'trampoline'), 'run', '--mode', 'sim', '--duration', '1']):
        r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (cmd, r.stdout, r.stderr)
        assert 'error: TRAMPOLINE_DDS_PROFILE=' in r.stderr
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
