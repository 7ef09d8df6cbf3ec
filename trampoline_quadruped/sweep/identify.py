"""
Sim-to-real identification: fit twin keys so that the twin's runs reproduce a bag.

The bag is read with :func:`~trampoline_quadruped.recording.timeseries.load_timeseries`
(``/imu/data`` and ``/foot_contacts`` only: a hardware bag has no ``/sim/odom`` and needs
none). The twin is the ROS-free closed loop with the bag's controller parameters, run for
the bag's duration; both are reduced to the same **features** after ``from_s`` (the start-up):

- ``stance_s``, ``flight_s`` and their spread ``stance_std_s``, ``flight_std_s``
  (:func:`~trampoline_quadruped.analysis.metrics.compute_metrics`);
- ``pitch_std``, ``roll_std`` (rad, about the mean: an IMU mounting offset does not count);
- the pitch and roll **spectrum**: the fraction of the detrended signal's power in the bands
  :data:`BANDS_HZ` (resampled to a uniform grid, Hann window);
- **contact timing per leg** (LF, RF, LH, RH): over the landings (a stance after a complete
  flight), the mean delay of the leg's first touchdown after the stance began
  (``td_<leg>``), the mean advance of its last liftoff before the stance ended
  (``lo_<leg>``), and its duty factor over the window (``duty_<leg>``).

**Loss** (:func:`loss`): the mean over features of ``((twin - bag) / scale)^2`` with
``scale = abs + rel * |bag|`` from :data:`SCALES`: mean stance 2 ms and flight 4 ms (a
mean over ten hops resolves well under the 5 ms sample; the stance is what pins the bed's
stiffness), their spreads 5 and 10 ms, angles 0.1 deg + 25 %, spectrum fractions 0.25,
per-leg timing 5 ms (one control tick), duty 0.02.
Spectrum fractions are weighted by ``min(1, bag std / 0.1 deg)`` (the shape of a still
signal's spectrum is noise). A feature that is NaN on one side only (no complete hop,
a leg never down) costs :data:`MISSING` = 25; a twin that tips when the bag did not,
:data:`TIPPED` = 100. With several seeds the loss is the mean over seeds.

**Optimiser**: CMA-ES (``cma``) in normalised coordinates ``z in [0, 1]`` per key (log scale
between the bounds of :data:`BOUNDS` for positive keys, linear for ``contact_debounce``),
starting from the base sim.yaml's values, each generation's candidates evaluated in
parallel on Dask; the start itself is one of the first generation. The fitted value of a
key is the one of the candidate with the lowest loss seen (so never worse than the start);
the spread printed is the standard deviation of the last generation.
"""
from dataclasses import dataclass, field
import math
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from ..analysis.metrics import compute_metrics
from ..core.legs import LEGS
from ..core.robot import RobotConfig
from ..sim import closed_loop
from ..sim.config import check_twin_key, set_twin_values, sim_config_from_doc, twin_value

#: spectrum bands, Hz (the hop is 2.5-3.5 Hz, the bed's pitch modes above)
BANDS_HZ = (0.5, 2.0, 4.0, 8.0, 16.0, 40.0)
#: (abs, rel) scale per feature family (prefix)
SCALES = {
    'stance_s': (0.002, 0.0), 'flight_s': (0.004, 0.0),
    'stance_std_s': (0.005, 0.0), 'flight_std_s': (0.010, 0.0),
    'pitch_std': (math.radians(0.1), 0.25), 'roll_std': (math.radians(0.1), 0.25),
    'pitch_band': (0.25, 0.0), 'roll_band': (0.25, 0.0),
    'td': (0.005, 0.0), 'lo': (0.005, 0.0), 'duty': (0.02, 0.0),
}
MISSING = 25.0
TIPPED = 100.0
STILL_RAD = math.radians(0.5)
#: default (low, high, log) search bounds of the keys the issue names
BOUNDS = {
    'trampoline.stiffness': (1000.0, 16000.0, True),
    'trampoline.damping': (2.0, 120.0, True),
    'trampoline.mass': (0.1, 4.0, True),
    'servo.position_gain': (0.02, 1.0, True),
    'servo.max_torque': (0.5, 15.0, True),
    'contact_debounce': (0.0, 0.02, False),
}


def _family(name: str) -> str:
    for prefix in ('pitch_band', 'roll_band', 'td', 'lo', 'duty'):
        if name.startswith(prefix + '_'):
            return prefix
    return name


def _band_fractions(t: np.ndarray, x: np.ndarray) -> List[float]:
    """Fraction of the detrended signal's power in each band of :data:`BANDS_HZ`."""
    nan = [float('nan')] * (len(BANDS_HZ) - 1)
    if t.size < 16:
        return nan
    dt = float(np.median(np.diff(t)))
    grid = np.arange(t[0], t[-1], dt)
    y = np.interp(grid, t, x)
    y = y - np.polyval(np.polyfit(grid - grid[0], y, 1), grid - grid[0])
    spec = np.abs(np.fft.rfft(y * np.hanning(y.size))) ** 2
    freq = np.fft.rfftfreq(y.size, dt)
    bands = [float(spec[(freq >= lo) & (freq < hi)].sum())
             for lo, hi in zip(BANDS_HZ[:-1], BANDS_HZ[1:])]
    total = sum(bands)
    if not total > 0:
        return nan
    return [b / total for b in bands]


def features(t, contacts, rpy, from_s: float = 0.0) -> Dict[str, float]:
    """
    Compute the identification features of one record (see the module docstring).

    :param t: sample times, shape (N,), s. :param contacts: (N, 4) bool, LF, RF, LH, RH.
    :param rpy: (N, 3) rad. :param from_s: samples before this time are ignored.
    :returns: feature name -> value (NaN when undefined); also ``tipped`` (0 or 1) and
        ``hops``, which the loss treats apart.
    """
    t = np.asarray(t, dtype=float)
    keep = t >= from_s
    t, c, r = t[keep], np.asarray(contacts, bool)[keep], np.asarray(rpy, float)[keep]
    if t.size < 10:
        raise ValueError(f'fewer than 10 samples after {from_s} s')
    m = compute_metrics(t, c, r)
    out: Dict[str, float] = {k: float(m[k]) for k in
                             ('stance_s', 'flight_s', 'stance_std_s', 'flight_std_s')}
    out['pitch_std'] = float(np.std(r[:, 1]))
    out['roll_std'] = float(np.std(r[:, 0]))
    for name, col in (('pitch', 1), ('roll', 0)):
        for i, f in enumerate(_band_fractions(t, r[:, col])):
            out[f'{name}_band_{BANDS_HZ[i]:g}_{BANDS_HZ[i + 1]:g}'] = f
    any_down = c.any(axis=1)
    d = np.diff(np.concatenate(([0], any_down.astype(np.int8), [0])))
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    landings = [(a, b) for a, b in zip(starts, ends) if a > 0 and b < t.size]
    for j, leg in enumerate(LEGS):
        td, lo = [], []
        for a, b in landings:
            down = np.nonzero(c[a:b, j])[0]
            if down.size:
                td.append(t[a + down[0]] - t[a])
                lo.append(t[b] - t[a + down[-1] + 1] if a + down[-1] + 1 < t.size else 0.0)
        out[f'td_{leg}'] = float(np.mean(td)) if td else float('nan')
        out[f'lo_{leg}'] = float(np.mean(lo)) if lo else float('nan')
        span = t[-1] - t[0]
        out[f'duty_{leg}'] = float(np.sum(np.diff(t) * c[:-1, j]) / span) if span > 0 \
            else float('nan')
    out['hops'] = float(m['hops'])
    out['tipped'] = float(bool(m['tipped']))
    return out


def loss(twin: Mapping[str, float], bag: Mapping[str, float]) -> float:
    """Return the loss of one twin run's features against the bag's (see the module docstring)."""
    total, n = 0.0, 0
    for name, b in bag.items():
        if name in ('hops', 'tipped'):
            continue
        v = twin.get(name, float('nan'))
        if not math.isfinite(b) and not math.isfinite(v):
            continue
        n += 1
        if not (math.isfinite(b) and math.isfinite(v)):
            total += MISSING
            continue
        a, rel = SCALES[_family(name)]
        w = 1.0
        if name.startswith('pitch_band') or name.startswith('roll_band'):
            std = bag['pitch_std' if name.startswith('pitch') else 'roll_std']
            w = min(1.0, std / STILL_RAD) if math.isfinite(std) else 0.0
        total += w * ((v - b) / (a + rel * abs(b))) ** 2
    out = total / max(n, 1)
    if twin.get('tipped', 0.0) > 0.5 and bag.get('tipped', 0.0) < 0.5:
        out += TIPPED
    return float(out)


@dataclass(frozen=True)
class Coordinates:
    """Map between CMA's normalised ``z in [0, 1]^d`` and the twin keys' values."""

    keys: Tuple[str, ...]
    low: Tuple[float, ...]
    high: Tuple[float, ...]
    log: Tuple[bool, ...]

    @classmethod
    def for_keys(cls, keys: Sequence[str],
                 bounds: Optional[Mapping[str, Tuple[float, float]]] = None
                 ) -> 'Coordinates':
        """
        Coordinates of ``keys`` (twin keys, ``sim.`` optional) with :data:`BOUNDS`.

        :param bounds: key -> (low, high) overriding or adding bounds (log scale if low > 0).
        :raises ValueError: unknown key, a key without bounds, or bad bounds.
        """
        ks, lo, hi, lg = [], [], [], []
        for key in keys:
            k = check_twin_key(key)
            if bounds and (key in bounds or k in bounds):
                a, b = bounds.get(key, bounds.get(k))
                log = a > 0
            elif k in BOUNDS:
                a, b, log = BOUNDS[k]
            else:
                raise ValueError(f'--fit {key}: no default search bounds; give them with '
                                 f'--bounds {k}=LOW,HIGH')
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ValueError(f'--bounds {k}: expected LOW < HIGH, got {a}, {b}')
            if k in ks:
                raise ValueError(f'--fit {key}: given twice')
            ks.append(k)
            lo.append(float(a))
            hi.append(float(b))
            lg.append(bool(log))
        if not ks:
            raise ValueError('--fit: no key given')
        return cls(tuple(ks), tuple(lo), tuple(hi), tuple(lg))

    def to_values(self, z: Sequence[float]) -> Dict[str, float]:
        """Twin key values of a normalised point (clipped to [0, 1])."""
        out = {}
        for k, a, b, log, zi in zip(self.keys, self.low, self.high, self.log, z):
            zi = min(1.0, max(0.0, float(zi)))
            out[k] = float(a * (b / a) ** zi) if log else float(a + (b - a) * zi)
        return out

    def to_z(self, values: Mapping[str, float]) -> List[float]:
        """Normalised point of key values (clipped into the bounds)."""
        z = []
        for k, a, b, log in zip(self.keys, self.low, self.high, self.log):
            v = min(b, max(a, float(values[k])))
            z.append(math.log(v / a) / math.log(b / a) if log else (v - a) / (b - a))
        return z


@dataclass(frozen=True)
class EvalTask:
    """One candidate: twin ``values`` run for each seed (on a worker)."""

    n: int
    values: Mapping[str, float]
    params: Mapping[str, Mapping[str, Any]]
    sim_doc: Mapping
    robot: RobotConfig
    duration_s: float
    from_s: float
    seeds: Tuple[int, ...] = (0,)
    series: bool = False


def evaluate(task: EvalTask) -> Dict[str, Any]:
    """
    Run a candidate (on a worker): its features per seed, or its error.

    :returns: ``{'features': [per seed], 'error': ''}``; with ``task.series`` also
        ``series`` (t, contacts, rpy of the first seed) for the plot.
    """
    try:
        doc = set_twin_values(task.sim_doc, task.values)
        sim = sim_config_from_doc(doc, 'fitted twin')
        feats, series = [], None
        for seed in task.seeds:
            rec = closed_loop.run(task.duration_s, task.params, task.robot, sim, seed=seed,
                                  stop_on_tip=True)
            feats.append(features(rec.t, rec.contacts, rec.rpy, task.from_s))
            if task.series and series is None:
                series = {'t': rec.t, 'contacts': rec.contacts, 'rpy': rec.rpy}
        return {'features': feats, 'series': series, 'error': ''}
    except Exception as exc:  # noqa: B902 - a failed candidate is scored, not fatal
        return {'features': [], 'series': None, 'error': f'{type(exc).__name__}: {exc}'}


def candidate_loss(result: Mapping[str, Any], bag: Mapping[str, float]) -> float:
    """Mean loss over the seeds of an :func:`evaluate` result (a failed run: 1e3)."""
    if result.get('error') or not result.get('features'):
        return 1e3
    return float(np.mean([loss(f, bag) for f in result['features']]))


@dataclass
class FitResult:
    """What :func:`fit` found."""

    keys: Tuple[str, ...]
    start: Dict[str, float]
    best: Dict[str, float]
    best_loss: float
    last_mean: Dict[str, float]
    last_std: Dict[str, float]
    evaluations: int
    generations: int
    history: List[Dict[str, Any]] = field(default_factory=list)


def fit(coords: Coordinates, start: Mapping[str, float], evaluate_batch, bag: Mapping,
        budget: int, popsize: Optional[int] = None, sigma0: float = 0.2, seed: int = 1,
        on_generation=None) -> FitResult:
    """
    CMA-ES over ``coords`` from ``start``.

    :param evaluate_batch: ``evaluate_batch(list of value dicts) -> list of evaluate()
        results`` in the same order (runs them in parallel).
    :param bag: the bag's features.
    :param budget: evaluations; whole generations of ``popsize`` are run (at least one).
    :param popsize: candidates per generation (None = CMA's default, 4 + 3 ln d).
    :param sigma0: initial step in normalised coordinates (the bounds span 1).
    :param seed: CMA's random seed (same seed, same candidates, same result).
    :param on_generation: called as ``on_generation(gen, values, losses)``.
    """
    import cma
    d = len(coords.keys)
    pop = int(popsize) if popsize else 4 + int(3 * math.log(d))
    pop = max(2, pop)
    gens = max(1, int(budget) // pop)
    x0 = coords.to_z(start)
    opts = {'bounds': [[0.0] * d, [1.0] * d], 'popsize': pop, 'seed': int(seed),
            'verbose': -9, 'maxfevals': gens * pop, 'tolfun': 0.0, 'tolx': 1e-6,
            'tolflatfitness': gens + 1}
    if d == 1:
        # cma needs two dimensions: a dummy coordinate that nothing reads
        x0 = x0 + [0.5]
        opts['bounds'] = [[0.0, 0.0], [1.0, 1.0]]
    es = cma.CMAEvolutionStrategy(x0, sigma0, opts)
    # the start is one of the first generation: the fit never ends worse than it began
    es.inject([x0], force=True)
    best, best_loss, history = dict(start), float('inf'), []
    last: List[Dict[str, float]] = []
    evals = 0
    for g in range(gens):
        zs = es.ask()
        values = [coords.to_values(z[:d]) for z in zs]
        results = evaluate_batch(values)
        losses = [candidate_loss(r, bag) for r in results]
        es.tell(zs, losses)
        evals += len(zs)
        for v, lv, r in zip(values, losses, results):
            history.append({'generation': g, **v, 'loss': lv, 'error': r.get('error', '')})
            if lv < best_loss:
                best, best_loss = v, lv
        last = values
        if on_generation:
            on_generation(g, values, losses)
    mean = {k: float(np.mean([v[k] for v in last])) for k in coords.keys}
    std = {k: float(np.std([v[k] for v in last])) for k in coords.keys}
    return FitResult(coords.keys, dict(start), best, best_loss, mean, std, evals, gens, history)


def start_values(sim_doc: Mapping, keys: Sequence[str]) -> Dict[str, float]:
    """Return the base twin's value of each key (the fit's start)."""
    cfg = sim_config_from_doc(sim_doc, 'sim config')
    return {check_twin_key(k): float(twin_value(cfg, k)) for k in keys}
