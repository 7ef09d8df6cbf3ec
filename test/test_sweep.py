"""`trampoline sweep`: keys, push schedule, the same table on any cluster, error rows, Ctrl-C."""
import csv
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
import yaml

from trampoline_quadruped.cli.main import main
from trampoline_quadruped.sim import closed_loop
from trampoline_quadruped.sim.config import (check_twin_key, load_sim_config_with,
                                             load_sim_doc, set_twin_values, twin_value)
from trampoline_quadruped.sweep import grid

ROOT = Path(__file__).resolve().parents[1]
HOPPING = str(ROOT / 'config' / 'hopping.yaml')
ENV = dict(os.environ, PYTHONPATH=f'{ROOT}{os.pathsep}{os.environ.get("PYTHONPATH", "")}',
           MPLBACKEND='Agg')


def test_twin_keys_set_the_active_bed_model_and_are_checked():
    doc, _ = load_sim_doc()
    plate = set_twin_values(doc, {'sim.trampoline': 'plate', 'trampoline.stiffness': 9000.0})
    cfg = load_sim_config_with(None, {'trampoline': 'plate', 'trampoline.stiffness': 9000.0})
    assert plate['trampolines']['plate']['stiffness'] == 9000.0
    assert doc['trampolines']['plate']['stiffness'] == 8000.0  # input left alone
    assert cfg.trampoline.model == 'plate' and twin_value(cfg, 'trampoline.stiffness') == 9000.0
    cfg = load_sim_config_with(None, {'servo.max_torque': 2.0, 'contact.friction': 0.5,
                                      'contact_debounce': 0.01})
    assert (cfg.servo.max_torque, cfg.friction, cfg.contact_debounce) == (2.0, 0.5, 0.01)
    with pytest.raises(ValueError, match='unknown twin key'):
        check_twin_key('sim.trampoline.stifness')
    with pytest.raises(ValueError, match='control_dt must be a whole multiple'):
        load_sim_config_with(None, {'control_dt': 0.0055})


@pytest.mark.parametrize('text, match', [
    ('balance_generator.k_py', 'expected NODE.PARAM='),
    ('k_py=0.1', 'expected NODE.PARAM='),
    ('balance_generator.k_py=0.1,,0.2', 'empty value'),
    ('balance_generator.kpy=0.1', "unknown parameter 'kpy'"),
    ('balance_generator.k_py=0.1,0.1', 'listed twice'),
    ('nosuch_node.k_py=0.1', "unknown node 'nosuch_node'"),
    ('sim.trampoline.stifness=3000', 'unknown twin key'),
    ('sim.trampoline.stiffness=-1', r'stiffness: -1.0 out of range'),
    ('gait_generator.gait=jump', 'gait'),
])
def test_bad_set_is_a_one_line_error(text, match):
    doc, _ = load_sim_doc()
    with pytest.raises(ValueError, match=match):
        grid.parse_set(text, doc)


def test_set_values_and_grid_order():
    doc, _ = load_sim_doc()
    a = grid.parse_set('balance_generator.k_py=0,0.25', doc)   # integers on a double: 0.0
    b = grid.parse_set('sim.trampoline.stiffness=3000,4000,5000', doc)
    assert a.values == (0.0, 0.25) and isinstance(a.values[0], float)
    pts = grid.points([a, b])
    assert len(pts) == 6 and pts[1] == {'balance_generator.k_py': 0.0,
                                        'sim.trampoline.stiffness': 4000}
    assert grid.column_names([a, b]) == ['k_py', 'stiffness']
    c = grid.parse_set('sim.contact.stiffness=1e4', doc)
    assert grid.column_names([b, c]) == ['sim.trampoline.stiffness', 'sim.contact.stiffness']
    assert grid.split_point(pts[5]) == ({'balance_generator': {'k_py': 0.25}},
                                        {'trampoline.stiffness': 5000})


def test_push_parse_and_a_lateral_push_moves_the_body():
    with pytest.raises(ValueError, match='8 numbers'):
        closed_loop.Push.parse('1,2,3')
    with pytest.raises(ValueError, match='DURATION > 0'):
        closed_loop.Push.parse('1,0,0,0,0,0,0,0')
    params = closed_loop.controller_params([HOPPING])
    push = closed_loop.Push.parse('1.0,0,0,100,0,0,0,0.05')
    assert push.force == (0.0, 0.0, 100.0) and push.duration_s == 0.05
    calm = closed_loop.run_with_pushes(1.5, params)
    pushed = closed_loop.run_with_pushes(1.5, params, pushes=[push])
    before = pushed.t < 1.0
    np.testing.assert_array_equal(pushed.pos[before], calm.pos[before])
    # 100 N up for 50 ms on 4.5 kg (44 N weight): about 0.6 m/s up, a hop of some cm
    after = (pushed.t >= 1.0) & (pushed.t < 1.4)
    assert pushed.pos[after, 2].max() - calm.pos[after, 2].max() > 0.01


def _listening(pid, children=True):
    """(address, port) that process ``pid`` (and its children) listen on (TCP)."""
    procs = [psutil.Process(pid)]
    if children:
        procs += procs[0].children(recursive=True)
    return {(c.laddr.ip, c.laddr.port) for p in procs for c in p.net_connections(kind='inet')
            if c.status == psutil.CONN_LISTEN}


def test_local_cluster_listens_on_loopback_only():
    from trampoline_quadruped.sweep.cluster import dask_client, worker_count
    before = _listening(os.getpid(), children=False)
    with dask_client(workers=2) as client:
        assert worker_count(client) == 2
        new = _listening(os.getpid()) - before   # the scheduler here, nannies and workers
        assert len(new) >= 5 and {ip for ip, _ in new} == {'127.0.0.1'}, new
        assert all(a.startswith('tcp://127.0.0.1:') for a in client.scheduler_info()['workers'])


def _read(path):
    with open(path, newline='') as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope='module')
def three_sweeps(tmp_path_factory):
    """Run the same sweep on 1 local worker, 2 local workers and a scheduler started by hand."""
    tmp = tmp_path_factory.mktemp('sweep')
    doc, _ = load_sim_doc()
    noisy = tmp / 'noisy_sim.yaml'  # orientation noise: the seeds change the runs
    noisy.write_text(yaml.safe_dump(set_twin_values(doc, {'imu.orientation_noise': 0.005})))
    args = ['sweep', '--params', HOPPING, '--sim', str(noisy),
            '--set', 'balance_generator.k_py=0.0,0.2865',
            '--set', 'gait_generator.stretch_delay=0.025,1.0',  # 1.0: fails the period rule
            '--seeds', '2', '--duration', '3', '--skip', '1']
    outs = {}
    for name, extra in (('one', ['--workers', '1']), ('two', ['--workers', '2'])):
        outs[name] = tmp / name
        assert main(args + extra + ['--out', str(outs[name])]) == 0
    sched_file = tmp / 'scheduler.json'
    dask = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
    # --dashboard-address too: without it the HTTP routes of both listen on 0.0.0.0
    loopback = ['--host', '127.0.0.1', '--no-dashboard', '--dashboard-address', '127.0.0.1:0']
    sched = subprocess.Popen(dask + loopback + ['--port', '0', '--scheduler-file',
                                                str(sched_file)], env=ENV,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60.0
        while not (sched_file.is_file() and sched_file.stat().st_size):
            assert sched.poll() is None and time.monotonic() < deadline, 'no scheduler'
            time.sleep(0.1)
        address = json.loads(sched_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:'), address
        worker = subprocess.Popen(
            [sys.executable, '-m', 'distributed.cli.dask_worker', address, '--nthreads', '1',
             '--nworkers', '1'] + loopback, env=ENV,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        outs['external'] = tmp / 'external'
        assert main(args + ['--scheduler', address, '--connect-timeout', '60',
                            '--out', str(outs['external'])]) == 0
        for p in (sched, worker):
            assert {ip for ip, _ in _listening(p.pid)} == {'127.0.0.1'}
    finally:
        for p in (worker, sched):
            if p is not None:
                p.terminate()
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
    return outs


def test_sweep_gives_the_same_table_on_one_two_and_an_external_cluster(three_sweeps):
    texts = {k: (v / 'results.csv').read_text() for k, v in three_sweeps.items()}
    assert texts['one'] == texts['two'] == texts['external']
    rows = _read(three_sweeps['one'] / 'results.csv')
    assert len(rows) == 8
    assert list(rows[0])[:4] == ['point', 'k_py', 'stretch_delay', 'seed']
    for col in ('stance_s', 'flight_s', 'hop_height_m', 'two_leg_landings', 'tipped', 'error'):
        assert col in rows[0]
    ok = [r for r in rows if not r['error']]
    assert len(ok) == 4 and all(float(r['stance_s']) > 0.03 for r in ok)
    # the seeds matter (orientation noise) and the table keeps them apart
    by_seed = {(r['point'], r['seed']): r['pitch_rms_rad'] for r in ok}
    assert by_seed[('0', '0')] != by_seed[('0', '1')]
    assert (three_sweeps['two'] / 'sweep_k_py_stretch_delay.png').is_file()


def test_a_failing_point_is_an_error_row_not_a_lost_sweep(three_sweeps):
    rows = _read(three_sweeps['two'] / 'results.csv')
    bad = [r for r in rows if r['error']]
    assert len(bad) == 4 and {r['stretch_delay'] for r in bad} == {'1.0'}
    assert all('stretch_delay' in r['error'] and r['stance_s'] == '' for r in bad)
    doc = yaml.safe_load((three_sweeps['two'] / 'results.json').read_text())
    assert doc['meta']['workers'] == 2 and len(doc['rows']) == 8
    assert doc['rows'][2]['error'] and doc['rows'][2]['stance_s'] is None


@pytest.mark.parametrize('argv, match', [
    (['--set', 'balance_generator.k_py'], 'expected NODE.PARAM='),
    (['--set', 'sim.trampoline.stifness=1'], 'unknown twin key'),
    (['--scheduler', 'nowhere'], 'expected tcp://HOST:PORT'),
    (['--scheduler', 'tcp://127.0.0.1:9', '--connect-timeout', '1'], 'cannot reach'),
    (['--params', '/nonexistent.yaml'], 'no such file'),
    (['--push', '1,2'], 'T,FX,FY,FZ,TX,TY,TZ,DURATION'),
    (['--duration', '-1'], '--duration'),
    (['--graph', '--push', '1,0,0,10,0,0,0,0.1'], 'not with --graph'),
])
def test_sweep_bad_input_exits_2_with_one_line(argv, match, capsys, tmp_path):
    assert main(['sweep', '--out', str(tmp_path)] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith('trampoline sweep: error: ') and match in err[-1]
    assert 'Traceback' not in '\n'.join(err)


def test_ctrl_c_cancels_the_rest_and_keeps_the_finished_rows(tmp_path):
    out = tmp_path / 'out'
    cmd = [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'sweep', '--params',
           HOPPING, '--set', 'sim.trampoline.stiffness=3500,4000,4500,5000,5500,6000',
           '--duration', '3', '--workers', '1', '--out', str(out)]
    # a test runner started in the background inherits SIGINT ignored: give Python its own
    p = subprocess.Popen(cmd, env=ENV, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                         text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        for line in p.stderr:
            if line.startswith('[1/6]'):
                p.send_signal(signal.SIGINT)
                break
        rest = p.stderr.read()
        assert p.wait(60) == 130, rest
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    m = re.search(r'interrupted: (\d+) runs cancelled, (\d+) finished rows', rest)
    assert m, rest
    cancelled, finished = int(m.group(1)), int(m.group(2))
    rows = _read(out / 'results.csv')
    # what it says it kept is what is in the file, and every point is either there or
    # cancelled: at least the one reported before the signal finished, at least one cancelled
    assert len(rows) == finished and finished + cancelled == 6, rest
    assert finished >= 1 and cancelled >= 1
    assert all(not r['error'] for r in rows)
    # the kept rows are finished runs: their own points, with their measured figures
    # (the column name: how `--set sim.trampoline.stiffness` is written into the table)
    key = next(k for k in rows[0] if k.endswith('stiffness'))
    assert {float(r[key]) for r in rows} <= {3500.0, 4000.0, 4500.0, 5000.0, 5500.0, 6000.0}
    assert all(float(r['stance_s']) > 0.03 for r in rows)


def test_sweep_and_identify_library_never_import_rclpy():
    code = ('import sys, trampoline_quadruped.sweep.runner, trampoline_quadruped.sweep.identify, '
            'trampoline_quadruped.sweep.cluster, trampoline_quadruped.sweep.plots; '
            'print(sorted(m for m in sys.modules '
            'if m.split(".")[0] in ("rclpy", "rosidl_runtime_py")))')
    r = subprocess.run([sys.executable, '-c', code], env=ENV, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == '[]'


def test_graph_sweep_runs_the_node_graph_and_agrees_with_the_closed_loop(tmp_path):
    """Each worker runs `trampoline run --mode sim` on a ROS domain of its own."""
    base = (int(os.environ['ROS_DOMAIN_ID']) + 7) % 100
    common = ['sweep', '--params', HOPPING, '--set', 'balance_generator.k_py=0.0,0.2865',
              '--duration', '3', '--skip', '1', '--workers', '2']
    assert main(common + ['--graph', '--domain-base', str(base),
                          '--out', str(tmp_path / 'graph')]) == 0
    assert main(common + ['--out', str(tmp_path / 'closed')]) == 0
    graph = _read(tmp_path / 'graph' / 'results.csv')
    closed = _read(tmp_path / 'closed' / 'results.csv')
    assert len(graph) == 2 and not any(r['error'] for r in graph)
    assert json.loads((tmp_path / 'graph' / 'results.json').read_text())['meta']['graph']
    for g, c in zip(graph, closed):
        # the graph and the closed loop agree tick for tick at first, then at the rounding
        # level (docs/twin.md): the same hops within one control tick
        assert abs(float(g['stance_s']) - float(c['stance_s'])) < 0.005
        assert abs(float(g['flight_s']) - float(c['flight_s'])) < 0.01
        assert g['tipped'] == c['tipped'] == 'False'
