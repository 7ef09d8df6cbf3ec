"""
``trampoline experiments``: the paper's section 4 experiments through the node graph.

- ``trampoline experiments NAME [--out DIR] [--seeds N] [--duration S]``: every run of NAME
  (``experiments/catalog.py``) through ``trampoline run --mode sim`` in lockstep, one
  process per run, each recording a bag; ``DIR/manifest.json`` lists the runs (bag, seed,
  parameter overrides) and the metrics measured from the bags; ``DIR/RESULTS.md`` has the
  claims that experiment covers.
- ``trampoline experiments all --out DIR``: every experiment into ``DIR/NAME/``, with a
  progress bar, then the report (``docs/RESULTS.md`` when run from the repository, or
  ``--results PATH``) and its figures (``DIR/figures/``, copied to ``img/results/`` beside
  the report).
- ``trampoline experiments report DIR``: the report again from DIR's manifests and bags,
  without running anything.
- ``trampoline experiments {yaw,move,bound,delay} --in-process``: the fast ROS-free path
  (``sim/experiments.py``, one process, no bag) with its own options.
"""
import json
import math
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Dict, List, Optional

from ..core.robot import config_path
from ..experiments.catalog import NAMES

IN_PROCESS = ('yaw', 'move', 'bound', 'delay')
DEFAULT_SEEDS = 3


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'experiments', help="the paper's experiments through the node graph, into bags "
        'and docs/RESULTS.md',
        description='Run the section 4 experiments of the paper on the twin through the '
        'real node graph (one recorded bag per run and seed), measure the bags and write '
        'the claims report. NAME is one of ' + ', '.join(NAMES) + '; "all" runs every one '
        'and regenerates docs/RESULTS.md; "report DIR" regenerates it from DIR. With '
        '--in-process, yaw/move/bound/delay run the fast ROS-free loop instead (no bag).')
    p.add_argument('which', choices=NAMES + ('all', 'report'), metavar='NAME')
    p.add_argument('dir', nargs='?', help='report: the directory of an earlier run')
    p.add_argument('--out', metavar='DIR', help='output directory (default: '
                   'bags/experiments/<NAME>-<time>)')
    p.add_argument('--seeds', type=int, default=DEFAULT_SEEDS, metavar='N',
                   help=f'seeds per run (sim_bridge seed 0..N-1; default {DEFAULT_SEEDS})')
    p.add_argument('--first-seed', type=int, default=0, metavar='S')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='shorten every run to S simulated seconds (tests, smoke runs)')
    p.add_argument('--results', metavar='PATH', help='where the report goes (all/report '
                   'default: docs/RESULTS.md in the repository, else DIR/RESULTS.md)')
    p.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    p.add_argument('--in-process', action='store_true',
                   help='yaw/move/bound/delay: the ROS-free closed loop, no bag (fast path)')
    g = p.add_argument_group('--in-process options')
    g.add_argument('--params', action='append', default=[], metavar='FILE',
                   help='controller presets (default: hopping.yaml; bound: bounding.yaml)')
    g.add_argument('--step-deg', type=float, default=45.0, help='yaw: set-point step')
    g.add_argument('--vx', type=float, default=0.0, help='move: forward command, m/s')
    g.add_argument('--vy', type=float, default=0.6, help='move: lateral command, m/s')
    g.add_argument('--for-s', type=float, default=3.0, help='move: command duration, s')
    g.add_argument('--no-eq29', action='store_true', help='bound: without Eq. 29')
    g.add_argument('--debounce', type=float, default=None, metavar='S',
                   help='bound: foot-switch debounce of the twin (default: sim.yaml)')
    g.add_argument('--delays', type=float, nargs='+', metavar='S',
                   help='delay: stretch delays t_d to sweep, s (default 0..0.06)')
    g.add_argument('--seed', type=int, default=0)
    g.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=run)


def _err(msg: str) -> int:
    print(f'trampoline experiments: error: {msg}', file=sys.stderr)
    return 2


def run(args) -> int:
    if args.in_process:
        if args.which not in IN_PROCESS:
            return _err(f'--in-process runs {", ".join(IN_PROCESS)} only')
        return run_in_process(args)
    if args.which == 'report':
        if not args.dir:
            return _err('report needs the directory of an earlier run: '
                        'trampoline experiments report DIR')
        return report(Path(args.dir), _results_path(args, Path(args.dir)),
                      figures=not args.no_figures)
    if args.dir:
        return _err(f'unexpected argument {args.dir!r} (use --out DIR)')
    if args.seeds < 1:
        return _err(f'--seeds must be >= 1, got {args.seeds}')
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        return _err(f'--duration must be a positive number of seconds, got {args.duration}')
    stamp = time.strftime('%Y%m%d-%H%M%S')
    out = Path(args.out or f'bags/experiments/{args.which}-{stamp}')
    names = list(NAMES) if args.which == 'all' else [args.which]
    return run_graph(names, out, args)


# -- through the graph -------------------------------------------------------------------
def _progress(total: int):
    """Return a tqdm bar when tqdm is installed, else one line per run on stderr."""
    try:
        from tqdm import tqdm
        return tqdm(total=total, unit='run', dynamic_ncols=True, file=sys.stderr)
    except ImportError:
        return _LineProgress(total)


class _LineProgress:
    def __init__(self, total: int):
        self.total, self.n, self.t0, self.desc = total, 0, time.monotonic(), ''

    def set_description(self, desc: str) -> None:
        self.desc = desc

    def update(self, k: int = 1) -> None:
        self.n += k
        el = time.monotonic() - self.t0
        eta = el / self.n * (self.total - self.n) if self.n else 0.0
        print(f'[{self.n}/{self.total}] {self.desc}  {el:.0f} s elapsed, ~{eta:.0f} s left',
              file=sys.stderr, flush=True)

    def write(self, msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    def close(self) -> None:
        pass


def run_graph(names: List[str], out: Path, args) -> int:
    from ..analysis.experiment_metrics import jsonable, run_metrics
    from ..experiments import catalog, runner
    try:
        plans = {n: catalog.expand(catalog.experiment(n), args.seeds, args.duration,
                                   args.first_seed) for n in names}
        for specs in plans.values():
            for s in specs:
                runner.params_sections(s.params, s.seed)
    except ValueError as exc:
        return _err(str(exc))
    single = len(names) == 1
    total = sum(len(v) for v in plans.values())
    bar = _progress(total)
    t0 = time.monotonic()
    failed = 0
    try:
        for name, specs in plans.items():
            d = out if single else out / name

            def done(spec, entry, name=name, d=d):
                nonlocal failed
                bar.set_description(f'{name} {spec.label} s{spec.seed}')
                bag = d / entry['bag']
                if entry['returncode'] != 0 or not bag.exists():
                    failed += 1
                    bar.write(f'{name} {spec.label} seed {spec.seed}: run failed '
                              f'(code {entry["returncode"]}), log {d / entry["log"]}')
                else:
                    try:
                        entry['metrics'] = jsonable(run_metrics(
                            bag, spec.settle_s, entry['commands'], _gait(spec)))
                    except (ValueError, OSError) as exc:
                        failed += 1
                        bar.write(f'{name} {spec.label} seed {spec.seed}: bag unreadable: '
                                  f'{exc}')
                bar.update(1)

            runner.run_experiment(name, specs, d, progress=done)
    finally:
        bar.close()
    wall = time.monotonic() - t0
    print(f'trampoline experiments: {total} runs in {wall:.0f} s, {failed} failed; '
          f'manifests under {out}', file=sys.stderr)
    (out / 'run.json').write_text(json.dumps(
        {'wall_s': round(wall), 'seeds': args.seeds, 'runs': total, 'failed': failed,
         'command': _command(names, args), 'twin': _twin_description(),
         'finished': time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, indent=2))
    results_path = (Path(args.results) if args.results else
                    (out / 'RESULTS.md' if single else _default_results(out)))
    rc = report(out, results_path, figures=not args.no_figures,
                meta_extra={'wall_s': f'{wall:.0f}', 'seeds': args.seeds,
                            'command': _command(names, args)})
    return 1 if failed else rc


def _gait(spec) -> str:
    return 'bound' if spec.preset == 'bounding.yaml' else 'hop'


def _command(names, args) -> str:
    parts = ['trampoline experiments', 'all' if len(names) > 1 else names[0]]
    if args.seeds != DEFAULT_SEEDS:
        parts.append(f'--seeds {args.seeds}')
    if args.duration is not None:
        parts.append(f'--duration {args.duration:g}')
    return '`' + ' '.join(parts) + '`'


def _repo_root() -> Optional[Path]:
    here = Path.cwd()
    px = here / 'package.xml'
    if (here / 'docs').is_dir() and px.is_file() and \
            'trampoline_quadruped' in px.read_text(errors='replace'):
        return here
    return None


def _default_results(out: Path) -> Path:
    root = _repo_root()
    return root / 'docs' / 'RESULTS.md' if root else out / 'RESULTS.md'


def _results_path(args, out: Path) -> Path:
    return Path(args.results) if args.results else _default_results(out)


def _manifest_dirs(out: Path) -> List[Path]:
    dirs = [out] if (out / 'manifest.json').is_file() else []
    dirs += sorted(p.parent for p in out.glob('*/manifest.json'))
    return dirs


def collect(out: Path, recompute: bool = True) -> Dict[str, List[dict]]:
    """
    Read every manifest under ``out`` (``out/manifest.json`` and ``out/*/manifest.json``).

    :param recompute: measure every bag again (the default: the report comes from the
        bags); False uses the metrics stored in the manifests.
    :returns: ``{experiment: [run entry with 'metrics' and 'bag_path']}``.
    """
    from ..analysis.experiment_metrics import jsonable, run_metrics
    from ..experiments.catalog import RunSpec
    from ..experiments.runner import read_manifest
    results: Dict[str, List[dict]] = {}
    for d in _manifest_dirs(out):
        m = read_manifest(d)
        for r in m['runs']:
            if recompute and Path(r['bag_path']).exists():
                spec = RunSpec.from_json(r)
                try:
                    r['metrics'] = jsonable(run_metrics(r['bag_path'], spec.settle_s,
                                                        r.get('commands', []), _gait(spec)))
                except (ValueError, OSError) as exc:
                    print(f'{r["bag_path"]}: {exc}', file=sys.stderr)
            if 'metrics' in r:
                results.setdefault(m['experiment'], []).append(r)
    return results


def _seeds_identical(results: Dict[str, List[dict]]) -> bool:
    """Whether every run is the same for all of its seeds (commands are deterministic)."""
    seen: Dict[tuple, str] = {}
    multi = False
    for exp, runs in results.items():
        for r in runs:
            key = (exp, r.get('label'))
            val = json.dumps(r.get('metrics', {}).get('steady'), sort_keys=True)
            if key in seen:
                multi = True
                if seen[key] != val:
                    return False
            seen[key] = val
    return multi


#: the files that make the twin (a commit touching none of them leaves the twin as it was)
TWIN_FILES = ('trampoline_quadruped/sim', 'trampoline_quadruped/nodes/sim_bridge.py',
              'trampoline_quadruped/core/params_sim.py', 'config/sim.yaml',
              'config/robot.yaml')


def _git(root: Path, *argv) -> str:
    try:
        return subprocess.run(['git', '-C', str(root)] + list(argv), capture_output=True,
                              text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ''


def _twin_description() -> str:
    """Name the twin these runs used: the branch and the last commit that changed it."""
    root = Path(__file__).resolve().parents[2]
    head = _git(root, 'log', '-1', '--format=%h')
    twin = _git(root, 'log', '-1', '--format=%h (%ad) %s', '--date=short', '--',
                *TWIN_FILES)
    branch = _git(root, 'rev-parse', '--abbrev-ref', 'HEAD')
    dirty = _git(root, 'status', '--porcelain', '--', *TWIN_FILES)
    if not twin:
        return f'the twin of {config_path("sim.yaml").parent} (not a git checkout)'
    extra = ' + uncommitted changes' if dirty else ''
    return (f'branch `{branch}` at {head}; the twin (sim/, sim_bridge, config/sim.yaml, '
            f'robot.yaml) last changed in {twin[:100]}{extra}')


def report(out: Path, results_path: Path, figures: bool = True,
           meta_extra: Optional[dict] = None) -> int:
    """Write the claims report for the manifests under ``out``; copy its figures beside it."""
    from ..analysis.results import claim_rows, render_markdown
    if not out.is_dir() or not _manifest_dirs(out):
        return _err(f'{out}: no manifest.json here or one level below')
    results = collect(out)
    figs: Dict[str, str] = {}
    if figures:
        from ..analysis.paper_figures import make_figures
        made = make_figures(results, out / 'figures')
        img = results_path.parent / 'img' / 'results'
        img.mkdir(parents=True, exist_ok=True)
        for key, src in made.items():
            dst = img / Path(src).name
            if Path(src).resolve() != dst.resolve():
                shutil.copyfile(src, dst)
            figs[key] = str(dst.relative_to(results_path.parent))
    rows = claim_rows(results, figs)
    meta = {'twin': _twin_description(),
            'runs': sum(len(v) for v in results.values()),
            'seeds': len({r.get('seed') for v in results.values() for r in v}),
            'out_dir': f'`{out}` (manifest.json per experiment)'}
    info = out / 'run.json'            # what `all` / NAME recorded about the run itself
    if info.is_file():
        try:
            rec = json.loads(info.read_text())
            meta.update({k: rec[k] for k in ('command', 'wall_s', 'finished', 'twin')
                         if rec.get(k) is not None})
        except (ValueError, OSError):
            pass
    meta.update(meta_extra or {})
    if _seeds_identical(results):
        meta['note'] = ('the seeds change nothing in this twin (no seeded noise or '
                        'imperfections): every run is the same for every seed (sd 0, n '
                        'counts repeats), the ones with commands too (the twin publishes '
                        "the scheduled /cmd_vel in the tick: sim_bridge's cmd_schedule)")
    results_path.parent.mkdir(parents=True, exist_ok=True)
    results_path.write_text(render_markdown(rows, meta))
    agree = sum(1 for r in rows if r['agrees'] is True)
    print(f'trampoline experiments: {agree}/{len(rows)} claims agree; report {results_path}')
    for r in rows:
        mark = {True: 'agrees', False: 'DISAGREES', None: 'not measured'}[r['agrees']]
        print(f'  {r["id"]:>3} {mark:13s} {r["paper"][:70]}')
    return 0


# -- in-process (no ROS, no bag) ---------------------------------------------------------
def run_in_process(args) -> int:
    from ..sim import experiments as ex
    default = 'bounding.yaml' if args.which == 'bound' else 'hopping.yaml'
    files = args.params or [str(config_path(default))]
    for v, name in ((args.step_deg, '--step-deg'), (args.vx, '--vx'), (args.vy, '--vy'),
                    (args.for_s, '--for-s'), (args.debounce or 0.0, '--debounce')):
        if not math.isfinite(v):
            return _err(f'{name} must be finite')
    try:
        if args.which == 'yaw':
            out = ex.yaw_step(files, args.step_deg, seed=args.seed)
        elif args.which == 'move':
            out = ex.velocity_step(files, args.vx, args.vy, for_s=args.for_s, seed=args.seed)
        elif args.which == 'bound':
            out = ex.bound(files, eq29=not args.no_eq29, seed=args.seed,
                           debounce_s=args.debounce)
        else:
            kw = {'delays_s': args.delays} if args.delays else {}
            out = ex.delay_sweep(files, seed=args.seed, **kw)
    except ValueError as exc:
        return _err(str(exc))
    if args.json:
        print(json.dumps(out, indent=2, default=float))
    elif args.which == 'delay':
        print('  t_d [s]  stance [s]  flight [s]  height [cm]  2-leg  tipped')
        for r in out['rows']:
            f = [r[k] if r[k] is not None else float('nan')
                 for k in ('stance_s', 'flight_s', 'hop_height_m')]
            print(f'  {r["t_d_s"]:7.3f}  {f[0]:10.3f}  {f[1]:10.3f}  {100 * f[2]:11.1f}  '
                  f'{r["two_leg_landings"]!s:>5}  {r["tipped"]}')
        print(f'  highest hop at t_d = {out["best_delay_s"]} s; paper: {out["paper"]}')
    else:
        for k, v in out.items():
            print(f'  {k:28s} {v:.4g}' if isinstance(v, float) else f'  {k:28s} {v}')
    return 0
