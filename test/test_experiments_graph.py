"""`trampoline experiments` through the node graph: catalog, overrides, report, one manifest."""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from trampoline_quadruped.analysis import results as res
from trampoline_quadruped.analysis.contact_runs import contact_runs
from trampoline_quadruped.analysis.experiment_metrics import run_metrics, yaw_metrics
from trampoline_quadruped.cli import main as cli
from trampoline_quadruped.core.command_schedule import (command_at, format_cmd_schedule,
                                                        parse_cmd_schedule)
from trampoline_quadruped.experiments import catalog, runner
from trampoline_quadruped.recording.reader import decode_messages
from trampoline_quadruped.recording.timeseries import load_timeseries

#: SPEC section 7, one id per claim (sub-ids where a claim names several cases)
SPEC7_IDS = ['1', '2', '2b', '3', '4a', '4b', '4c', '5', '6a', '6b', '6c', '6d', '7a', '7b',
             '8a', '8b', '9']


# -- pure: catalog, overrides, the command script ----------------------------------------
@pytest.mark.parametrize('name', catalog.NAMES)
def test_every_experiment_has_runs_with_known_parameters(name):
    specs = catalog.experiment(name)
    assert specs and len({s.label for s in specs}) == len(specs)
    for s in specs:
        body = runner.params_sections(s.params, seed=7)
        assert body['sim_bridge']['ros__parameters']['seed'] == 7
        for c in s.commands:
            assert c.end_s <= s.duration_s


def test_catalog_matches_the_paper():
    hb = {s.tags['case']: s.params['k_py'] for s in catalog.experiment('hop-balance')}
    assert hb == {'paper': 0.2865, 'off': 0.0, 'common': -0.2865}
    td = [s.params['stretch_delay'] for s in catalog.experiment('delay')]
    assert td[0] == 0.0 and td[-1] == 0.06 and 0.03 in td
    assert all(s.params['phi_st'] == pytest.approx(0.02 * math.pi, abs=1e-6)
               for s in catalog.experiment('delay'))
    (turn,) = catalog.experiment('yaw')
    assert sum(c.wz * (c.end_s - c.start_s) for c in turn.commands) == \
        pytest.approx(math.pi / 4)
    bound = catalog.experiment('bound')
    assert {(s.tags['eq29'], s.tags['l_a_m']) for s in bound} >= {
        (True, 0.015), (False, 0.015), (True, 0.040), (False, 0.040)}
    assert all(s.params['k_bx'] == 0.0 for s in bound if not s.tags['eq29'])
    moves = {s.tags['case']: s.commands[0] for s in catalog.experiment('bound-motion')}
    assert moves['lateral'].vy == 0.4 and moves['forward'].vx == 0.2
    with pytest.raises(ValueError, match='unknown experiment'):
        catalog.experiment('nope')


def test_expand_makes_seeds_and_shortens_runs():
    specs = catalog.expand(catalog.experiment('move'), seeds=3, duration_s=6.0)
    assert [s.seed for s in specs] == [0, 1, 2, 0, 1, 2]
    for s in specs:
        assert s.duration_s == 6.0 and s.settle_s <= 3.0
        assert all(c.end_s <= 6.0 for c in s.commands)
    assert catalog.expand(catalog.experiment('yaw'), 1, duration_s=4.0)[0].commands == ()
    with pytest.raises(ValueError, match='seeds'):
        catalog.expand(catalog.experiment('yaw'), 0)
    with pytest.raises(ValueError, match='duration'):
        catalog.expand(catalog.experiment('yaw'), 1, duration_s=-1.0)


def test_overrides_go_to_the_nodes_that_declare_them():
    body = runner.params_sections({'k_py': 0, 'stretch_delay': 0.03, 'gait': 'bound',
                                   'sim_bridge.contact_debounce': 0.01})
    assert body['balance_generator']['ros__parameters']['k_py'] == 0.0   # int -> double
    assert isinstance(body['balance_generator']['ros__parameters']['k_py'], float)
    assert body['gait_generator']['ros__parameters']['stretch_delay'] == 0.03
    for node in ('gait_generator', 'balance_generator', 'motion_generator'):
        assert body[node]['ros__parameters']['gait'] == 'bound'
    assert body['sim_bridge']['ros__parameters'] == {'contact_debounce': 0.01}
    with pytest.raises(ValueError, match='no node of the sim graph'):
        runner.params_sections({'not_a_param': 1.0})
    with pytest.raises(ValueError, match='not a node'):
        runner.params_sections({'imu_driver.port': 'x'})
    with pytest.raises(ValueError, match='has no parameter'):
        runner.params_sections({'foot_mux.k_py': 1.0})


def test_command_schedule_publishes_inside_windows_and_zeros_after():
    w = [(1.0, 2.0, (0.0, 0.6, 0.0))]
    assert command_at(w, 0.5) is None
    assert command_at(w, 1.0) == (0.0, 0.6, 0.0)
    assert command_at(w, 2.05) == (0.0, 0.0, 0.0)
    assert command_at(w, 2.2) is None


def test_command_schedule_text_round_trips_and_refuses_bad_entries():
    (turn,) = catalog.experiment('yaw')
    text = format_cmd_schedule(turn.commands)
    back = parse_cmd_schedule(text)
    assert [(a, b, c) for a, b, c in back] == [
        (c.start_s, c.end_s, (c.vx, c.vy, c.wz)) for c in turn.commands]
    assert format_cmd_schedule([{'start_s': 1, 'end_s': 2, 'vy': 0.4}]) == \
        '1.0,2.0,0.0,0.4,0.0'
    assert parse_cmd_schedule('') == [] and parse_cmd_schedule(' ; ') == []
    assert parse_cmd_schedule('3,4,0,0,1; 1,2,0.1,0,0')[0][0] == 1.0     # sorted by start
    for bad, why in (('1,2,0,0', '5 numbers'), ('1,2,0,0,nan', 'non-finite'),
                     ('2,1,0,0,0', 'START < END'), ('-1,1,0,0,0', 'START < END'),
                     ('1,2,x,0,0', 'could not convert')):
        with pytest.raises(ValueError, match=r'cmd_schedule\[0\]') as e:
            parse_cmd_schedule(bad)
        assert why in str(e.value)


def test_yaw_settle_time_from_a_synthetic_step():
    t = np.arange(0.0, 10.0, 0.005)
    target = math.pi / 4
    yaw = np.where(t < 2.0, 0.0, target * (1 - np.exp(-(t - 2.0) / 0.8)))
    m = yaw_metrics(t, yaw, [{'start_s': 2.0, 'end_s': 2.785, 'wz': 1.0}])
    assert m['yaw_target_deg'] == pytest.approx(45.0, abs=0.1)
    # 10 % band of a first-order response: 0.8 ln 10 = 1.84 s, plus the lag of the trailing
    # 0.3 s moving mean (half its window, 0.15 s), to within a sample or two
    assert m['yaw_settle_s'] == pytest.approx(0.8 * math.log(10.0) + 0.15, abs=0.015)
    m = yaw_metrics(t, np.zeros_like(t), [{'start_s': 2.0, 'end_s': 2.785, 'wz': 1.0}])
    assert m['yaw_settle_s'] is None


# -- pure: the report --------------------------------------------------------------------
def _run(exp, seed, tags, label='x', commands=(), **metrics):
    return {'label': label, 'seed': seed, 'tags': tags, 'params': {}, 'commands': list(commands),
            'metrics': metrics}


def _fake_results(seeds=(0, 1)):
    hop = {'stance_s': 0.10, 'flight_s': 0.24, 'hop_height_m': 0.07, 'pitch_rms_rad': 0.001,
           'pitch_max_rad': 0.004, 'roll_max_rad': 0.001, 'two_leg_landings': 0,
           'landings': 14}
    off = dict(hop, pitch_rms_rad=0.03, pitch_max_rad=0.09, two_leg_landings=5)
    r = {'hop-balance': [], 'delay': [], 'bound': []}
    for s in seeds:
        r['hop-balance'] += [_run('hop-balance', s, {'case': 'paper'}, steady=hop,
                                  tipped=False),
                             _run('hop-balance', s, {'case': 'off'}, steady=off, tipped=False)]
        for td, h in ((0.0, 0.02), (0.03, 0.075 + 0.001 * s), (0.06, 0.02)):
            r['delay'].append(_run('delay', s, {'t_d_s': td},
                                   steady={'hop_height_m': h, 'flight_s': 0.2}))
        r['bound'].append(_run('bound', s, {'eq29': True, 'l_a_m': 0.030}, tipped=False,
                               steady={'pitch_pp_deg': 20.0, 'pitch_period_s': 0.29,
                                       'bound_period_s': 0.29, 'flight_fraction': 0.1,
                                       'four_down_per_cycle_s': 0.05}))
    return r


def test_report_has_every_claim_once_in_the_spec_order():
    rows = res.claim_rows(_fake_results())
    assert [r['id'] for r in rows] == SPEC7_IDS
    by = {r['id']: r for r in rows}
    assert by['1']['agrees'] is True and '0.100 ± 0.000 s' in by['1']['twin']
    assert by['2']['agrees'] is True
    assert by['2b']['agrees'] is None                   # no common-law runs given
    assert by['3']['agrees'] is True and 't_d = 0.03 s' in by['3']['twin']
    assert by['6a']['agrees'] is True
    assert by['6b']['agrees'] is False and 'Momentum bound' in by['6b']['why']
    assert by['6c']['agrees'] is False
    assert by['9']['agrees'] is None and 'bound-motion' in by['9']['twin']


def test_report_mean_and_sd_over_seeds():
    assert res.fmt([1.0, 3.0], 's', digits=1) == '2.0 ± 1.4 s'
    assert res.fmt([2.0], digits=2) == '2.00 ± 0.00'
    assert res.fmt([]) == 'n/a'
    rows = {r['id']: r for r in res.claim_rows(_fake_results((0, 1, 2)))}
    assert '(n = 3)' in rows['1']['twin']


def test_report_markdown_table_and_reasons():
    rows = res.claim_rows(_fake_results(), {'fig13': 'img/results/fig13.png'})
    md = res.render_markdown(rows, {'seeds': 2, 'twin': 'test twin'})
    table = [ln for ln in md.splitlines() if ln.split(' | ')[0][2:] in SPEC7_IDS]
    assert len(table) == len(SPEC7_IDS)
    assert all(ln.count(' | ') == 5 for ln in table)           # six columns, no stray pipes
    assert '[img/results/fig13.png](img/results/fig13.png)' in md
    assert '## Where the twin disagrees, and why' in md and 'Momentum bound' in md
    assert '- Twin: test twin' in md


def test_balance_off_like_balance_on_disagrees():
    r = _fake_results()
    for run in r['hop-balance']:
        run['metrics']['steady'] = dict(r['hop-balance'][0]['metrics']['steady'])
    rows = {x['id']: x for x in res.claim_rows(r)}
    assert rows['2']['agrees'] is False and rows['2']['why']


# -- through the graph -------------------------------------------------------------------
def test_one_experiment_through_the_graph_writes_a_manifest_of_bags(tmp_path):
    out = tmp_path / 'hb'
    rc = cli.main(['experiments', 'hop-balance', '--seeds', '1', '--duration', '4',
                   '--out', str(out), '--no-figures'])
    assert rc == 0
    manifest = json.loads((out / 'manifest.json').read_text())
    assert manifest['experiment'] == 'hop-balance'
    runs = manifest['runs']
    assert [r['params'] for r in runs] == [{'k_py': 0.2865}, {'k_py': 0.0}, {'k_py': -0.2865}]
    assert [r['seed'] for r in runs] == [0, 0, 0]
    for r in runs:
        bag = out / r['bag']
        assert bag.is_file() and bag.stat().st_size > 10_000, r
        assert r['returncode'] == 0
        # the metrics in the manifest are the bag's, measured by the `trampoline bag` code
        again = run_metrics(bag, r['settle_s'], r['commands'])
        assert again['steady']['hops'] == r['metrics']['steady']['hops'] > 0
        assert r['metrics']['duration_s'] == pytest.approx(4.0, abs=0.02)
        pfile = (out / r['params_file']).read_text()
        assert 'k_py' in pfile and 'seed: 0' in pfile
    # the override reached the node: balance off publishes exactly zero offsets
    by = {r['label']: out / r['bag'] for r in runs}

    def offsets(bag):
        return np.array([[p.z for p in m.polygon.points] for _, _, _, m in
                         decode_messages(bag, ['/balance/foot_offsets'])])
    assert len(offsets(by['off'])) > 100 and not offsets(by['off']).any()
    assert offsets(by['paper']).any()
    # The imperfect twin (the default): a clean start through the graph (no stance or flight
    # under 30 ms after the first touchdown), and balance off is worse than balance on.
    on, off = load_timeseries(by['paper']), load_timeseries(by['off'])
    assert contact_runs(on.t, on.contacts)['short_runs'] == 0

    def pitch_max(s):
        return float(np.max(np.abs(s.rpy[s.t >= 1.5, 1])))
    assert pitch_max(off) > 1.5 * pitch_max(on), (pitch_max(off), pitch_max(on))
    assert (out / 'RESULTS.md').is_file()
    assert '| 1 |' in (out / 'RESULTS.md').read_text()


def test_report_regenerates_from_a_directory_without_running(tmp_path, capsys):
    assert cli.main(['experiments', 'report', str(tmp_path)]) == 2
    assert 'no manifest.json' in capsys.readouterr().err
    d = tmp_path / 'x'
    runner.write_manifest(d, 'hop-balance', [])
    target = tmp_path / 'docs' / 'RESULTS.md'
    assert cli.main(['experiments', 'report', str(tmp_path), '--results', str(target),
                     '--no-figures']) == 0
    text = target.read_text()
    assert text.count('not measured') >= len(SPEC7_IDS)


def test_bad_arguments(capsys):
    assert cli.main(['experiments', 'hop-balance', '--seeds', '0']) == 2
    assert cli.main(['experiments', 'all', '--duration', 'nan']) == 2
    assert cli.main(['experiments', 'hop-balance', '--in-process']) == 2
    assert cli.main(['experiments', 'report']) == 2
    assert Path.cwd().exists()


def test_fig12_from_metric_rows(tmp_path):
    from trampoline_quadruped.analysis.paper_figures import fig12
    rows = [{'t_d_s': td, 'stance_s': 0.1, 'flight_s': f} for td, f in
            ((0.0, 0.15), (0.03, 0.25), (0.03, 0.24), (0.06, None))]
    png = fig12(rows, tmp_path / 'f.png')
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_a_run_with_commands_is_the_same_run_again(tmp_path):
    """The twin publishes the scheduled /cmd_vel in the tick: same seed, same run."""
    spec = catalog.expand([s for s in catalog.experiment('move')
                           if s.tags['case'] == 'lateral'], seeds=1, duration_s=6.0)[0]
    assert spec.commands
    runs = [runner.run_one(spec, tmp_path / name) for name in ('a', 'b')]
    assert all(r['returncode'] == 0 for r in runs), runs
    bags = [tmp_path / name / r['bag'] for name, r in zip(('a', 'b'), runs)]
    pfile = (tmp_path / 'a' / runs[0]['params_file']).read_text()
    assert 'cmd_schedule' in pfile

    def cmd_and_feet(bag):
        cmds = [(m.linear.x, m.linear.y, m.angular.z)
                for _, _, _, m in decode_messages(bag, ['/cmd_vel'])]
        feet = [(m.header.stamp.sec, m.header.stamp.nanosec,
                 tuple((p.x, p.y, p.z) for p in m.polygon.points))
                for _, _, _, m in decode_messages(bag, ['/foot_positions'])]
        return cmds, feet
    (cmd_a, feet_a), (cmd_b, feet_b) = cmd_and_feet(bags[0]), cmd_and_feet(bags[1])
    window = spec.commands[0]
    want = round((window.end_s - window.start_s) / 0.005)
    # every tick of the window (here it runs to the end of the shortened run), from the twin
    assert abs(sum(1 for c in cmd_a if c == (window.vx, window.vy, window.wz)) - want) <= 1
    assert set(cmd_a) <= {(window.vx, window.vy, window.wz), (0.0, 0.0, 0.0)}
    assert cmd_a == cmd_b
    # bit-identical commands to the servos, tick by tick, in both runs
    assert len(feet_a) > 1000 and feet_a == feet_b
