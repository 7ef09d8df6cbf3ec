"""
The launch files and ``trampoline run`` start the same nodes with the same parameters.

``launch`` and ``launch_ros`` are not on PyPI, so the launch files run here against stand-in
modules that record what they are given; what is checked: every name they import from
launch exists in the Jazzy API we rely on (and nothing else is imported), the node list and
the parameter files and overrides equal ``trampoline run``'s. That the real launch runs
them is for a colcon install (README).
"""
import argparse
import ast
from pathlib import Path
import runpy
import sys
import types

import pytest

from trampoline_quadruped.cli import graph, run

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = {'sim': ROOT / 'launch' / 'sim.launch.py',
          'hardware': ROOT / 'launch' / 'robot.launch.py'}
#: the Jazzy launch API the files may use (launch 3.4, launch_ros 0.26)
LAUNCH_API = {'launch': {'LaunchDescription'},
              'launch.actions': {'DeclareLaunchArgument', 'OpaqueFunction'},
              'launch.substitutions': {'LaunchConfiguration'},
              'launch_ros.actions': {'Node'}}


def _run_args(mode, record):
    return graph.run_args(mode, record)


@pytest.mark.parametrize('mode', ['sim', 'hardware'])
@pytest.mark.parametrize('record', [None, 'bags/x.mcap'])
def test_node_list_is_trampoline_runs_plus_the_state_publisher(mode, record):
    names = graph.node_names(mode, bool(record))
    ran = run._node_names(_run_args(mode, record))
    # `trampoline run` starts state_publisher once the hook from graph.py is in run.py;
    # either way the rest is the same list in the same order.
    assert [n for n in names if n != 'state_publisher'] == \
        [n for n in ran if n != 'state_publisher']
    assert names.index('state_publisher') == len(graph.DRIVERS[mode])
    for name in names:
        expect = run._overrides(name, _run_args(mode, record))
        got = graph.node_overrides(name, mode, record)
        if name == 'sim_bridge':
            assert got.pop('min_imu_subscribers') == 5 + bool(record)
            expect.pop('min_imu_subscribers', None)
        assert got == expect
        assert name in graph.CLASSES


def test_separate_processes_keep_a_longer_hold_from_the_params_files(tmp_path):
    # `trampoline run --separate-processes` waits for its own subscribers before tick 0;
    # a params file that asks for more (a test or a user holding tick 0) is not lowered
    hold = tmp_path / 'hold.yaml'
    hold.write_text('sim_bridge:\n  ros__parameters:\n    min_imu_subscribers: 99\n')
    args = graph.run_args('sim', None)
    assert run._overrides('sim_bridge', args)['min_imu_subscribers'] == 5
    args.params = [str(hold)]
    assert run._overrides('sim_bridge', args)['min_imu_subscribers'] == 99


def test_launch_files_import_only_the_known_launch_api():
    from trampoline_quadruped.cli import launch_description
    for path in [*LAUNCH.values(), Path(launch_description.__file__)]:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                raise AssertionError(f'{path.name}: plain import {ast.dump(node)}')
            if isinstance(node, ast.ImportFrom):
                names = {a.name for a in node.names}
                if node.level:                                  # the package's own
                    continue
                if node.module.startswith('trampoline_quadruped'):
                    mod = __import__(node.module, fromlist=list(names))
                    assert all(hasattr(mod, n) for n in names), (path.name, node.module)
                else:
                    assert names <= LAUNCH_API.get(node.module, set()), (path.name,
                                                                         node.module, names)


class _Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def fake_launch(monkeypatch):
    """Stand-in launch / launch_ros modules; LaunchConfiguration reads ``values``."""
    values = {}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return values.get(self.name, context[self.name])

    mods = {'launch': {'LaunchDescription': _Recorder},
            'launch.actions': {'DeclareLaunchArgument': _Recorder, 'OpaqueFunction': _Recorder},
            'launch.substitutions': {'LaunchConfiguration': LaunchConfiguration},
            'launch_ros': {}, 'launch_ros.actions': {'Node': _Recorder}}
    for name, attrs in mods.items():
        mod = types.ModuleType(name)
        for k, v in attrs.items():
            setattr(mod, k, v)
        monkeypatch.setitem(sys.modules, name, mod)
    return values


def _launch(path, values, fake_values):
    desc = runpy.run_path(str(path))['generate_launch_description']()
    actions = desc.args[0]
    declared = {a.args[0]: a.kwargs['default_value'] for a in actions[:-1]}
    fake_values.update(values)
    return declared, actions[-1].kwargs['function'](declared)


@pytest.mark.parametrize('mode', ['sim', 'hardware'])
def test_launch_files_start_trampoline_runs_graph(mode, fake_launch, tmp_path):
    declared, nodes = _launch(LAUNCH[mode], {}, fake_launch)
    assert declared == {'params': '', 'record': '', 'foxglove': ''}
    assert [n.kwargs['executable'] for n in nodes] == graph.node_names(mode, False)
    presets = [str(Path(p).resolve()) for p in graph.default_params(mode)]
    for n in nodes:
        *files, overrides = n.kwargs['parameters']
        assert files == presets
        assert overrides == graph.node_overrides(n.kwargs['name'], mode)
        assert n.kwargs['package'] == 'trampoline_quadruped'
    extra = tmp_path / 'extra.yaml'
    extra.write_text('balance_generator:\n  ros__parameters: {k_py: 0.25}\n')
    bag = str(tmp_path / 'b.mcap')
    _, nodes = _launch(LAUNCH[mode], {'params': f'{presets[0]},{extra}', 'record': bag,
                                      'foxglove': '8800'}, fake_launch)
    names = [n.kwargs['name'] for n in nodes]
    assert names == graph.node_names(mode, True) + ['foxglove_server']
    by_name = {n.kwargs['name']: n.kwargs['parameters'] for n in nodes}
    assert by_name['mcap_recorder'][-1]['output'] == bag
    assert by_name['foxglove_server'][-1]['port'] == 8800
    assert by_name['gait_generator'][:-1] == [presets[0], str(extra.resolve())]
    extra.write_text('balance_generator:\n  ros__parameters: {k_py: 2}\n')   # int for a double
    with pytest.raises(ValueError, match='k_py'):
        _launch(LAUNCH[mode], {'params': str(extra)}, fake_launch)
    with pytest.raises(ValueError, match='no such file'):
        _launch(LAUNCH[mode], {'params': str(tmp_path / 'missing.yaml')}, fake_launch)


def test_foxglove_option_of_trampoline_run():
    p = argparse.ArgumentParser()
    graph.add_foxglove_argument(p)
    assert p.parse_args([]).foxglove is None
    assert p.parse_args(['--foxglove']).foxglove == graph.DEFAULT_FOXGLOVE_PORT
    assert p.parse_args(['--foxglove', '9000']).foxglove == 9000
    cmd = graph.foxglove_command('sim', ['/a.yaml'], 9000)
    assert cmd[1:3] == ['-m', 'trampoline_quadruped.nodes.foxglove_server']
    assert cmd[-4:] == ['-p', 'port:=9000', '-p', 'use_sim_time:=true']
    assert '--params-file' in cmd and '/a.yaml' in cmd
    assert 'use_sim_time:=true' not in graph.foxglove_command('hardware', [], 9000)
    with pytest.raises(ValueError, match='0..65535'):
        graph.foxglove_command('sim', [], 70000)
    assert graph.start_foxglove(argparse.Namespace(foxglove=None, mode='sim'), []) is None
    args = graph.run_args('hardware', 'b/', separate_processes=False)
    assert (args.mode, args.record, args.separate_processes) == ('hardware', 'b/', False)
    with pytest.raises(ValueError, match='mode'):
        graph.node_names('moon', False)
