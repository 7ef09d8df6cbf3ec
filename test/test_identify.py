"""
`trampoline identify`: features and loss, bad input, and the closed loop of identification.

The closing test records a twin bag through the node graph (`trampoline run --mode sim`) on
a hidden bed (stiffness 4500 N/m, damping 27 N s/m per strip; the fit starts from sim.yaml's
4000 / 20), copies only what a hardware bag has (`/imu/data`, `/foot_contacts`,
`/foot_positions`: no `/sim/odom`) and fits stiffness and damping back.
"""
import math
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
import yaml

from trampoline_quadruped.cli.main import main
from trampoline_quadruped.recording.reader import iter_messages
from trampoline_quadruped.recording.writer import BagWriter, TopicInfo
from trampoline_quadruped.sim import closed_loop
from trampoline_quadruped.sim.config import load_sim_config, load_sim_doc, set_twin_values
from trampoline_quadruped.sweep import identify

ROOT = Path(__file__).resolve().parents[1]
HOPPING = str(ROOT / 'config' / 'hopping.yaml')
HIDDEN = {'trampoline.stiffness': 4500.0, 'trampoline.damping': 27.0}
#: recovered within 5 % (stiffness) and 12 % (damping) of the hidden values, and closer
#: than the start (11 % and 26 % off). Measured here: 4384 N/m and 26.3 N s/m (2.6 % and
#: 2.7 % off). Damping is the weaker key of a 5 s bag: in the loss landscape around the
#: hidden bed, +-11 % damping moves the loss by under 0.05 where +-4 % stiffness moves it
#: by 0.08-0.4 (docs/SCALING.md), hence the wider tolerance.
TOLERANCE = {'trampoline.stiffness': 0.05, 'trampoline.damping': 0.12}
HARDWARE_TOPICS = ('/imu/data', '/foot_contacts', '/foot_positions')


def test_features_of_a_regular_hop_and_the_loss_is_zero_on_itself():
    params = closed_loop.controller_params([HOPPING])
    rec = closed_loop.run(5.0, params)
    f = identify.features(rec.t, rec.contacts, rec.rpy, 1.5)
    assert 0.08 < f['stance_s'] < 0.13 and 0.15 < f['flight_s'] < 0.3
    bands = [v for k, v in f.items() if k.startswith('pitch_band')]
    assert len(bands) == len(identify.BANDS_HZ) - 1 and math.isclose(sum(bands), 1.0)
    for leg in ('LF', 'RF', 'LH', 'RH'):
        assert 0.0 <= f[f'td_{leg}'] < 0.05 and 0.2 < f[f'duty_{leg}'] < 0.5
    assert identify.loss(f, f) == 0.0
    other = dict(f, flight_s=f['flight_s'] + 0.004)   # one scale off on one feature
    n = len([k for k in f if k not in ('hops', 'tipped')])
    assert identify.loss(other, f) == pytest.approx(1.0 / n)
    assert identify.loss(dict(f, tipped=1.0), f) >= identify.TIPPED
    assert identify.loss(dict(f, stance_s=float('nan')), f) >= identify.MISSING / n


def test_coordinates_round_trip_and_bounds():
    c = identify.Coordinates.for_keys(['sim.trampoline.stiffness', 'contact_debounce'])
    assert c.keys == ('trampoline.stiffness', 'contact_debounce')
    v = {'trampoline.stiffness': 4000.0, 'contact_debounce': 0.005}
    np.testing.assert_allclose(list(c.to_values(c.to_z(v)).values()), list(v.values()))
    assert c.to_values([0.0, 1.0]) == {'trampoline.stiffness': 1000.0,
                                       'contact_debounce': 0.02}
    with pytest.raises(ValueError, match='no default search bounds'):
        identify.Coordinates.for_keys(['imu.gyro_noise'])
    with pytest.raises(ValueError, match='unknown twin key'):
        identify.Coordinates.for_keys(['trampoline.stiff'])


def _copy_topics(src: Path, dst: Path, topics) -> None:
    """Copy the raw CDR of ``topics`` into a new bag through the project's writer."""
    w = BagWriter(str(dst))
    seen = set()
    for schema, channel, msg in iter_messages(src, topics):
        if channel.topic not in seen:
            w.add_topic(TopicInfo(channel.topic, schema.name, schema.data.decode(),
                                  channel.metadata.get('offered_qos_profiles', ''),
                                  ))
            seen.add(channel.topic)
        w.push(channel.topic, msg.log_time, msg.data)
    w.close()
    assert w.dropped == 0 and seen == set(topics)


@pytest.fixture(scope='module')
def hidden_bag(tmp_path_factory):
    """Record a 5 s twin bag of the graph on the hidden bed, with only the hardware topics."""
    tmp = tmp_path_factory.mktemp('identify')
    doc, _ = load_sim_doc()
    sim = tmp / 'hidden_sim.yaml'
    sim.write_text(yaml.safe_dump(set_twin_values(doc, HIDDEN)))
    bridge = tmp / 'bridge.yaml'
    bridge.write_text(f'sim_bridge:\n  ros__parameters:\n    sim_config: {sim}\n')
    full = tmp / 'full.mcap'
    env = dict(os.environ, PYTHONPATH=f'{ROOT}{os.pathsep}{os.environ.get("PYTHONPATH", "")}')
    r = subprocess.run([sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run',
                        '--mode', 'sim', '--params', HOPPING, '--params', str(bridge),
                        '--duration', '5', '--record', str(full), '--quiet'],
                       env=env, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    bag = tmp / 'hardware_like.mcap'
    _copy_topics(full, bag, HARDWARE_TOPICS)
    return bag


def test_identify_recovers_a_hidden_bed_from_a_twin_bag(hidden_bag, tmp_path, capsys):
    out = tmp_path / 'fit.yaml'
    rc = main(['identify', str(hidden_bag), '--params', HOPPING, '--fit',
               'trampoline.stiffness,trampoline.damping', '--budget', '36', '--popsize', '6',
               '--sigma', '0.08', '--settle', '1.5', '--workers', '2', '--out', str(out)])
    text = capsys.readouterr().out
    assert rc == 0, text
    cfg = load_sim_config(out)   # what sim_bridge -p sim_config:=fit.yaml does
    got = {'trampoline.stiffness': cfg.trampoline.stiffness,
           'trampoline.damping': cfg.trampoline.damping}
    start = load_sim_config()
    start = {'trampoline.stiffness': start.trampoline.stiffness,
             'trampoline.damping': start.trampoline.damping}
    for key, tol in TOLERANCE.items():
        err = abs(got[key] - HIDDEN[key]) / HIDDEN[key]
        assert err < tol, f'{key}: {got[key]:.4g}, hidden {HIDDEN[key]}\n{text}'
        assert err < abs(start[key] - HIDDEN[key]) / HIDDEN[key]
        assert key in text   # printed with its spread
    assert cfg.servo == load_sim_config().servo   # the rest of sim.yaml is kept
    assert out.with_suffix('.png').is_file()


@pytest.mark.parametrize('make, match', [
    (lambda p: None, 'no such bag'),
    (lambda p: p.write_bytes(b'\x89MCAP0\r\n garbage'), 'bag'),
    (lambda p: p.write_text('not a bag'), 'bag'),
])
def test_identify_bad_bag_exits_2_with_one_line(make, match, tmp_path, capsys):
    bag = tmp_path / 'x.mcap'
    make(bag)
    assert main(['identify', str(bag), '--out', str(tmp_path / 'f.yaml')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith('trampoline identify: error: ') and match in err[-1]
    assert 'Traceback' not in '\n'.join(err)


@pytest.mark.parametrize('argv, match', [
    (['--fit', 'trampoline.stifness'], 'unknown twin key'),
    (['--fit', 'imu.gyro_noise'], 'no default search bounds'),
    (['--bounds', 'trampoline.stiffness=5'], 'KEY=LOW,HIGH'),
    (['--budget', '0'], '--budget'),
    (['--scheduler', 'x'], 'tcp://HOST:PORT'),
])
def test_identify_bad_options_exit_2(argv, match, tmp_path, capsys):
    bag = tmp_path / 'x.mcap'
    bag.write_text('')
    assert main(['identify', str(bag), '--out', str(tmp_path / 'f.yaml')] + argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert match in err[-1] and 'Traceback' not in '\n'.join(err)
