"""Mux (sum, clamp, safety latch, tick assembly) and params (tables, YAML validation)."""
import math

import numpy as np
import pytest

from trampoline_quadruped.core import params as P
from trampoline_quadruped.core.controller import Controller
from trampoline_quadruped.core.mux import FootMux, MuxParams, TickAssembler
from trampoline_quadruped.core.robot import config_dir, load_robot_config

ROBOT = load_robot_config()
Z = np.zeros((4, 3))


def _mux(**kw):
    return FootMux(MuxParams(**kw), ROBOT)


def test_sum_and_workspace_clamp():
    m = _mux()
    gait = ROBOT.nominal_stance
    bal = np.zeros((4, 3))
    bal[0, 2] = 0.01
    mot = np.zeros((4, 3))
    mot[1, 0] = 0.2                               # far outside the x limit
    out = m.step(gait, bal, mot, 0.0, 0.0)
    assert not out.safe
    assert out.feet[0, 2] == pytest.approx(ROBOT.stance_z + 0.01)
    assert out.feet[1, 0] == pytest.approx(ROBOT.workspace_high[1, 0])
    assert list(out.clamped) == [False, True, False, False]
    # Vertical stroke: 12.5 mm down, 42.5 mm up.
    up = m.step(gait + [0, 0, 0.1], Z, Z, 0.0, 0.0).feet[:, 2]
    down = m.step(gait - [0, 0, 0.1], Z, Z, 0.0, 0.0).feet[:, 2]
    np.testing.assert_allclose(up, ROBOT.stance_z + 0.0425)
    np.testing.assert_allclose(down, ROBOT.stance_z - 0.0125)


def test_sum_and_clamp_equal_the_array_formula():
    # step() sums and clamps in plain floats: the same numbers as numpy's clip of the sum
    m = _mux()
    rng = np.random.default_rng(5)
    for _ in range(300):
        g = ROBOT.nominal_stance + rng.normal(0.0, 0.03, (4, 3))
        b, mo = rng.normal(0.0, 0.02, (4, 3)), rng.normal(0.0, 0.02, (4, 3))
        total = g + b + mo
        feet = np.clip(total, ROBOT.workspace_low, ROBOT.workspace_high)
        out = m.step(g, b, mo, 0.0, 0.0)
        np.testing.assert_array_equal(out.feet, feet)
        np.testing.assert_array_equal(out.clamped, np.any(np.abs(feet - total) > 1e-12, axis=1))
        assert out.feet.shape == (4, 3) and out.clamped.dtype == bool


@pytest.mark.parametrize('inputs, rp, reason', [
    ((np.full((4, 3), np.nan), Z, Z), (0.0, 0.0), 'gait input'),
    ((Z, Z, None), (0.0, 0.0), 'motion input'),
    ((Z, np.zeros((3, 3)), Z), (0.0, 0.0), 'balance input'),
    ((Z, Z, Z), (0.0, 0.7), 'tilt'),
    ((Z, Z, Z), (-0.61, 0.0), 'tilt'),
    ((Z, Z, Z), (float('nan'), 0.0), 'attitude non-finite'),
])
def test_safety_latches_safe_stance_until_reset(inputs, rp, reason):
    m = _mux(tilt_limit=0.6)
    out = m.step(*inputs, *rp)
    assert out.safe and reason in out.reason
    np.testing.assert_allclose(out.feet, ROBOT.nominal_stance)
    # Latched: good input does not release it.
    out = m.step(ROBOT.nominal_stance + [0, 0, 0.02], Z, Z, 0.0, 0.0)
    assert out.safe
    was, why = m.reset()
    assert was and reason in why
    out = m.step(ROBOT.nominal_stance + [0, 0, 0.02], Z, Z, 0.0, 0.0)
    assert not out.safe
    assert out.feet[0, 2] == pytest.approx(ROBOT.stance_z + 0.02)


def test_stale_input_latches():
    m = _mux(stale_timeout=0.03)
    m.check_ages({'imu': 0.01, 'gait': None})
    assert not m.latched
    m.check_ages({'imu': 0.01, 'gait': 0.05})
    assert m.latched and 'gait stale' in m.reason


def test_tick_assembler_matches_stamps_and_counts_late():
    a = TickAssembler()
    a.add('gait', 100, np.ones((4, 3)))          # arrives before the mux sees the IMU
    a.imu(100)
    a.add('balance', 100, Z)
    assert not a.ready()
    a.add('motion', 100, Z)
    assert a.ready()
    stamp, got = a.take()
    assert stamp == 100 and got['gait'][0, 0] == 1.0
    a.imu(105)
    a.add('gait', 105, 2 * np.ones((4, 3)))
    a.add('balance', 100, Z)                     # an old stamp: stray
    stamp, got = a.take()                        # deadline: balance/motion from latest
    assert got['gait'][0, 0] == 2.0 and got['motion'] is not None
    assert a.counters == {'complete': 1, 'late_ticks': 1, 'startup_ticks': 0, 'late_inputs': 2,
                          'missing_inputs': 0, 'stray': 1, 'superseded': 0}


def test_tick_assembler_start_up_ticks_are_not_late():
    # Before a generator has ever answered, its absence is the start-up, not a slow tick;
    # once it has spoken, missing it makes the tick late.
    a = TickAssembler()
    a.imu(100)
    a.take()                                     # nobody has spoken yet
    a.imu(105)
    a.add('gait', 105, Z)
    a.take()                                     # balance and motion never spoke
    assert a.counters['late_ticks'] == 0 and a.counters['startup_ticks'] == 2
    assert a.counters['missing_inputs'] == 5
    for name in ('balance', 'motion'):
        a.add(name, 105, Z)                      # stray now, but they have spoken
    a.imu(110)
    a.add('gait', 110, Z)
    a.take()                                     # balance and motion late
    assert a.counters['late_ticks'] == 1 and a.counters['startup_ticks'] == 2
    assert a.counters['late_inputs'] == 2


def test_tick_assembler_serves_back_to_back_imu_samples_with_their_own_outputs():
    # Two IMU samples read in one go: both ticks wait, and each is completed by the outputs
    # carrying its stamp (queued behind the second sample), not by the previous tick's.
    a = TickAssembler(max_pending=2)
    a.imu(100)
    a.imu(105)
    assert a.pending == 100 and a.n_pending == 2 and a.full()
    for name in ('gait', 'balance', 'motion'):
        a.add(name, 100, np.full((4, 3), 1.0))
    assert a.ready()
    stamp, got = a.take()
    assert stamp == 100 and got['gait'][0, 0] == 1.0
    assert not a.ready() and a.pending == 105
    for name in ('gait', 'balance', 'motion'):
        a.add(name, 105, np.full((4, 3), 2.0))
    stamp, got = a.take()
    assert stamp == 105 and all(v[0, 0] == 2.0 for v in got.values())
    assert a.counters['complete'] == 2 and a.counters['late_ticks'] == 0
    a.imu(110)
    a.imu(115)
    a.imu(120)                                   # over max_pending: 110 is superseded
    assert a.pending == 115 and a.counters['superseded'] == 1
    a.imu(50)                                    # time went back: start over
    assert a.pending == 50 and a.n_pending == 1 and a.counters['superseded'] == 3
    with pytest.raises(ValueError, match='max_pending'):
        TickAssembler(max_pending=0)


def test_every_shipped_preset_validates():
    files = sorted(config_dir().glob('*.yaml'))
    presets = [f for f in files if 'ros__parameters' in f.read_text()]
    assert {'hopping.yaml', 'bounding.yaml'} <= {f.name for f in presets}
    for f in presets:
        P.validate_files([f])
        for node in P.NODE_SPECS:
            P.load_params([f], node)


def test_presets_carry_the_paper_tables():
    hop = Controller.from_files(ROBOT, [config_dir() / 'hopping.yaml'])
    g = hop.gait.params
    assert (g.gait, g.period) == ('hop', 2.0)
    assert g.phi_co == pytest.approx(0.08 * math.pi, abs=1e-4)
    assert g.phi_st == pytest.approx(0.035 * math.pi, abs=1e-4)
    assert g.phi_off == pytest.approx(0.025 * math.pi)
    assert hop.balance.params.k_py == pytest.approx(5e-3 * 180 / math.pi, abs=1e-4)
    bound = Controller.from_files(ROBOT, [config_dir() / 'bounding.yaml'])
    assert bound.gait.params.gait == 'bound'
    assert bound.balance.params.k_bx == pytest.approx(0.04 * 180 / math.pi, abs=1e-3)
    assert bound.gait.params.bound_trigger_rate_max == pytest.approx(math.radians(30),
                                                                     abs=1e-4)


def test_later_files_override_and_node_sections_beat_wildcards(tmp_path):
    a = tmp_path / 'a.yaml'
    a.write_text('/**:\n  ros__parameters: {gait: bound}\n'
                 'gait_generator:\n  ros__parameters: {gait: stand, period: 1.0}\n')
    b = tmp_path / 'b.yaml'
    b.write_text('/**:\n  ros__parameters: {period: 3.0}\n')
    v = P.load_params([a], 'gait_generator')
    assert v['gait'] == 'stand' and v['period'] == 1.0 and isinstance(v['period'], float)
    assert P.load_params([a], 'balance_generator')['gait'] == 'bound'
    assert P.load_params([a, b], 'gait_generator')['period'] == 3.0
    # Within a file, sections apply in order (as rcl does): a later /** wins.
    c = tmp_path / 'c.yaml'
    c.write_text('balance_generator:\n  ros__parameters: {k_py: 0.1}\n'
                 '/**:\n  ros__parameters: {k_py: 0.2}\n')
    assert P.load_params([c], 'balance_generator')['k_py'] == 0.2


@pytest.mark.parametrize('text, match', [
    ('gait_generator: [1, 2\n', 'malformed YAML'),
    ('- 1\n', 'expected a mapping'),
    ('gait_generator:\n  period: 2.0\n', 'ros__parameters'),
    ('gait_generator:\n  ros__parameters: {periodd: 2.0}\n',
     r'gait_generator\.periodd: unknown parameter'),
    ('/**:\n  ros__parameters: {k_pyy: 2.0}\n', r'/\*\*\.k_pyy: unknown parameter'),
    ('nosuchnode:\n  ros__parameters: {a: 1}\n', 'unknown node'),
    ('balance_generator:\n  ros__parameters: {k_py: 9.0}\n', r'k_py: 9.0 is above'),
    ('/**:\n  ros__parameters: {gait: trot}\n', 'must be one of'),
    ('foot_mux:\n  ros__parameters: {tilt_limit: fast}\n', 'expected a number'),
    ('gait_generator:\n  ros__parameters: {period: 2}\n', r'write 2\.0, not 2'),
])
def test_bad_yaml_names_file_key_and_reason(tmp_path, text, match):
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        P.validate_files([f])
    assert 'bad.yaml' in str(info.value)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match='cannot read params file'):
        P.load_params([tmp_path / 'none.yaml'], 'foot_mux')


def test_spec_tables_are_consistent():
    for node, table in P.NODE_SPECS.items():
        names = [s.name for s in table]
        assert len(names) == len(set(names)), node
        for s in table:
            assert s.description, (node, s.name)
            assert s.check(s.default) is None
    with pytest.raises(TypeError, match='float'):
        P.ParamSpec('x', 1, 'an int default for a double')


def test_contacts_timeout_is_a_validated_foot_mux_parameter():
    spec = P.specs_for('foot_mux')['contacts_timeout']
    assert spec.default == MuxParams().contacts_timeout == 0.04
    values = P.defaults('foot_mux')
    assert MuxParams.from_dict({**values, 'contacts_timeout': 0.1}).contacts_timeout == 0.1
    with pytest.raises(ValueError, match='contacts_timeout'):
        MuxParams.from_dict({**values, 'contacts_timeout': 0.001})
