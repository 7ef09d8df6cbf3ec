"""
``trampoline identify BAG``: fit twin keys (bed, servos, switches) so the twin reproduces a bag.

CMA-ES (``cma``) over the ``--fit`` keys, each generation's candidates run in parallel on
Dask (``--workers`` / ``--scheduler`` as for ``trampoline sweep``); the features and the
loss are documented in ``trampoline_quadruped/sweep/identify.py`` and docs/SCALING.md. Writes
a complete sim.yaml with the fitted values (``sim_bridge -p sim_config:=FIT.yaml``) and a
plot of the bag against the fitted twin.
"""
import math
from pathlib import Path
import sys
import time
import uuid

import yaml

from .sweep import add_cluster_args, add_twin_args, check_cluster_args, error, load_base

PROG = 'trampoline identify'
DEFAULT_FIT = 'trampoline.stiffness,trampoline.damping'


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'identify', help='fit the twin (bed, servos, switches) to a recorded bag, on Dask',
        description="Fit twin keys with CMA-ES so that the twin, run with the bag's "
        "controller parameters (--params), reproduces the bag's stance and flight "
        'durations and spread, pitch and roll statistics and spectrum and per-leg contact '
        'timing. Works on bags of the robot (no /sim/odom needed) and of the twin. Give BAG '
        'before --params FILE ... (which takes every file name after it).')
    p.add_argument('bag', help='the recorded bag (x.mcap or a bag directory)')
    add_twin_args(p)
    p.add_argument('--fit', default=DEFAULT_FIT, metavar='KEY,KEY,...',
                   help='twin keys to fit (default: %(default)s); with default bounds: '
                   'trampoline.stiffness, trampoline.damping, trampoline.mass (of the active '
                   'bed model), servo.position_gain, servo.max_torque, contact_debounce')
    p.add_argument('--bounds', action='append', default=[], metavar='KEY=LOW,HIGH',
                   help='search bounds of a key (log scale when LOW > 0); repeatable')
    p.add_argument('--budget', type=int, default=48, metavar='N',
                   help='twin evaluations (whole generations of --popsize)')
    p.add_argument('--popsize', type=int, default=None, metavar='N',
                   help="candidates per generation (default: CMA-ES's 4 + 3 ln d)")
    p.add_argument('--sigma', type=float, default=0.2,
                   help="initial CMA-ES step, as a fraction of each key's (log) range")
    p.add_argument('--cma-seed', type=int, default=1, help='CMA-ES seed (same seed, same fit)')
    p.add_argument('--seeds', type=int, default=1, metavar='N',
                   help='twin seeds per candidate (the loss is their mean)')
    p.add_argument('--settle', type=float, default=2.0, metavar='S',
                   help='features skip the first S seconds of the bag and of the twin')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='use at most S seconds of the bag (default: all of it)')
    add_cluster_args(p)
    p.add_argument('--out', default='fit.yaml', metavar='FIT.yaml',
                   help='the fitted sim.yaml (a plot FIT.png is written beside it)')
    p.set_defaults(func=run)


def _bounds(items):
    out = {}
    for text in items:
        key, eq, rest = text.partition('=')
        try:
            lo, hi = (float(v) for v in rest.split(','))
        except ValueError:
            raise ValueError(f'--bounds {text!r}: expected KEY=LOW,HIGH') from None
        if not eq:
            raise ValueError(f'--bounds {text!r}: expected KEY=LOW,HIGH')
        out[key.strip()] = (lo, hi)
    return out


def _load_bag(path: str, settle: float, duration):
    from ..recording.timeseries import load_timeseries
    from ..sweep.identify import features
    if not Path(path).exists():
        raise ValueError(f'{path}: no such bag')
    try:
        bag = load_timeseries(path)
    except (ValueError, OSError) as exc:
        raise ValueError(f'{path}: cannot read the bag ({exc})') from None
    except Exception as exc:  # noqa: B902 - a damaged file of any kind is one error line
        raise ValueError(f'{path}: not a readable bag ({type(exc).__name__}: {exc})') from None
    t, c, r = bag.t, bag.contacts, bag.rpy
    if duration is not None:
        keep = t <= duration
        t, c, r = t[keep], c[keep], r[keep]
    if t.size < 20 or t[-1] <= settle + 1.0:
        raise ValueError(f'{path}: {t[-1] if t.size else 0:.1f} s of /imu/data: needs more '
                         f'than --settle ({settle:g} s) + 1 s')
    if not len(bag.contact_t):
        raise ValueError(f'{path}: no /foot_contacts messages')
    feats = features(t, c, r, settle)
    if not (math.isfinite(feats['stance_s']) and math.isfinite(feats['flight_s'])):
        raise ValueError(f'{path}: no complete stance and flight after {settle:g} s: '
                         'nothing to fit (is the robot hopping?)')
    return (t, c, r), feats


def _plot(png: Path, bag_series, twin_series, bag_feats, twin_feats, fit_text: str) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    from ..sweep.identify import _family, SCALES
    t, c, r = bag_series
    fig, ax = plt.subplots(4, 1, figsize=(9, 10))
    ax[0].plot(t, np.degrees(r[:, 1]), label='bag', lw=0.8)
    ax[1].plot(t, np.degrees(r[:, 0]), label='bag', lw=0.8)
    ax[2].plot(t, c[:, :2].any(axis=1) + 1.1, label='bag fore', lw=0.8)
    ax[2].plot(t, c[:, 2:].any(axis=1) + 0.0, label='bag hind', lw=0.8)
    if twin_series is not None:
        tt, tc, tr = twin_series['t'], twin_series['contacts'], twin_series['rpy']
        ax[0].plot(tt, np.degrees(tr[:, 1]), '--', label='fitted twin', lw=0.8)
        ax[1].plot(tt, np.degrees(tr[:, 0]), '--', label='fitted twin', lw=0.8)
        ax[2].plot(tt, tc[:, :2].any(axis=1) * 0.9 + 1.15, '--', label='twin fore', lw=0.8)
        ax[2].plot(tt, tc[:, 2:].any(axis=1) * 0.9 + 0.05, '--', label='twin hind', lw=0.8)
    ax[0].set_ylabel('pitch [deg]')
    ax[1].set_ylabel('roll [deg]')
    ax[2].set_ylabel('on ground')
    ax[2].set_xlabel('t [s]')
    for a in ax[:3]:
        a.legend(fontsize=7, loc='upper right')
        a.grid(True, alpha=0.3)
    names = [k for k in bag_feats if k not in ('hops', 'tipped')]
    err = []
    for k in names:
        b, v = bag_feats[k], twin_feats.get(k, float('nan'))
        a, rel = SCALES[_family(k)]
        err.append((v - b) / (a + rel * abs(b)) if math.isfinite(b) and math.isfinite(v)
                   else float('nan'))
    ax[3].bar(range(len(names)), err)
    ax[3].set_xticks(range(len(names)))
    ax[3].set_xticklabels(names, rotation=90, fontsize=6)
    ax[3].set_ylabel('(twin - bag) / scale')
    ax[3].axhline(0, color='k', lw=0.5)
    fig.suptitle(fit_text, fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)


def run(args) -> int:
    from ..sim.config import load_sim_config, set_twin_values, sim_config_from_doc
    from ..sweep import cluster
    from ..sweep import identify as ident
    try:
        for name, v, low in (('--budget', args.budget, 1), ('--seeds', args.seeds, 1)):
            if v < low:
                raise ValueError(f'{name} must be >= {low}, got {v}')
        if args.popsize is not None and args.popsize < 2:
            raise ValueError(f'--popsize must be >= 2, got {args.popsize}')
        if not (math.isfinite(args.sigma) and 0 < args.sigma <= 1):
            raise ValueError(f'--sigma must be in (0, 1], got {args.sigma}')
        if not (math.isfinite(args.settle) and args.settle >= 0):
            raise ValueError(f'--settle must be >= 0, got {args.settle}')
        if args.duration is not None and not (math.isfinite(args.duration)
                                              and args.duration > 0):
            raise ValueError(f'--duration must be > 0, got {args.duration}')
        check_cluster_args(args)
        keys = [k.strip() for k in args.fit.split(',') if k.strip()]
        coords = ident.Coordinates.for_keys(keys, _bounds(args.bounds))
        files, params, doc, robot = load_base(args)
        start = ident.start_values(doc, coords.keys)
        bag_series, bag_feats = _load_bag(args.bag, args.settle, args.duration)
    except ValueError as exc:
        return error(str(exc), PROG)
    duration = float(round(bag_series[0][-1], 3))
    seeds = tuple(range(args.seeds))
    out = Path(args.out)
    tag = uuid.uuid4().hex[:12]
    counter = [0]
    print(f'{PROG}: {args.bag}: {duration:.1f} s, stance {bag_feats["stance_s"]:.3f} +- '
          f'{bag_feats["stance_std_s"]:.3f} s, flight {bag_feats["flight_s"]:.3f} +- '
          f'{bag_feats["flight_std_s"]:.3f} s ({int(bag_feats["hops"])} hops after '
          f'{args.settle:g} s); fitting {", ".join(coords.keys)}', file=sys.stderr)
    t0 = time.monotonic()
    try:
        with cluster.dask_client(args.workers, args.scheduler,
                                 args.connect_timeout) as client:
            n_workers = cluster.worker_count(client)

            def batch(values_list, series=False):
                tasks = []
                for v in values_list:
                    tasks.append(ident.EvalTask(counter[0], v, params, doc, robot, duration,
                                                args.settle, seeds, series))
                    counter[0] += 1
                futs = [client.submit(ident.evaluate, tk, key=f'trampoline-fit-{tag}-{tk.n}',
                                      pure=False) for tk in tasks]
                try:
                    return client.gather(futs)
                except KeyboardInterrupt:
                    client.cancel(futs)
                    raise

            def on_gen(g, values, losses):
                i = min(range(len(losses)), key=losses.__getitem__)
                best = ' '.join(f'{k}={values[i][k]:.4g}' for k in coords.keys)
                print(f'generation {g + 1}: best loss {losses[i]:.3f} ({best})',
                      file=sys.stderr, flush=True)

            res = ident.fit(coords, start, batch, bag_feats, args.budget, args.popsize,
                            args.sigma, args.cma_seed, on_gen)
            final = batch([res.best], series=True)[0]
            start_res = batch([start])[0]
    except cluster.ClusterError as exc:
        return error(str(exc), PROG)
    except KeyboardInterrupt:
        print(f'{PROG}: interrupted: nothing written', file=sys.stderr)
        return 130
    wall = time.monotonic() - t0
    fitted_doc = set_twin_values(doc, res.best)
    sim_config_from_doc(fitted_doc, str(out))
    header = (f'# sim.yaml fitted by: trampoline identify {args.bag} --fit '
              f'{",".join(coords.keys)} --budget {args.budget}\n'
              f'# base: {args.sim or "the shipped config/sim.yaml"}; controller: '
              f'{", ".join(files)}\n'
              f'# loss {res.best_loss:.4g} (start {ident.candidate_loss(start_res, bag_feats):.4g}'
              f') after {res.evaluations} evaluations in {res.generations} generations\n'
              + ''.join(f'# {k}: {res.best[k]:.6g} (start {start[k]:.6g}, last generation '
                        f'{res.last_mean[k]:.6g} +- {res.last_std[k]:.2g})\n'
                        for k in coords.keys))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(header + yaml.safe_dump(fitted_doc, sort_keys=False))
    load_sim_config(out)  # what sim_bridge will do with it
    png = out.with_suffix('.png')
    twin_feats = final['features'][0] if final.get('features') else {}
    _plot(png, bag_series, final.get('series'), bag_feats, twin_feats,
          ' '.join(f'{k}={res.best[k]:.4g}' for k in coords.keys)
          + f' loss {res.best_loss:.3g}')
    print(f'{"key":24s} {"start":>10s} {"fitted":>10s}   last generation (mean +- std)')
    for k in coords.keys:
        print(f'{k:24s} {start[k]:10.5g} {res.best[k]:10.5g}   {res.last_mean[k]:.5g} +- '
              f'{res.last_std[k]:.2g}')
    print(f'loss {res.best_loss:.4g} (start {ident.candidate_loss(start_res, bag_feats):.4g})'
          f' after {res.evaluations} evaluations on {n_workers} workers in {wall:.1f} s')
    print(f'wrote {out} and {png}')
    return 0
