"""
``trampoline sweep``: closed-loop twin runs over a grid of parameters x seeds, on Dask.

Every point x seed is one ROS-free closed loop (``sim/closed_loop.py``: the controller
objects the nodes wrap, on the twin) run as one Dask task, on a local cluster bound to
127.0.0.1 (``--workers N``, the default) or an existing scheduler (``--scheduler``). Writes
``OUT/results.csv``, ``OUT/results.json`` and a plot (docs/SCALING.md, README).
"""
import argparse
import functools
import math
from pathlib import Path
import sys
import time
import uuid

from ..core.robot import config_path

PROG = 'trampoline sweep'


def add_cluster_args(p: argparse.ArgumentParser) -> None:
    """Add ``--workers N | --scheduler ADDR`` (shared with ``trampoline identify``)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument('--workers', type=int, default=None, metavar='N',
                   help='local Dask cluster of N worker processes on 127.0.0.1 (default: '
                   'the number of cores)')
    g.add_argument('--scheduler', default=None, metavar='tcp://HOST:PORT',
                   help='use an existing Dask scheduler instead (docs/SCALING.md)')
    p.add_argument('--connect-timeout', type=float, default=10.0, metavar='S',
                   help='with --scheduler: wait this long for it and for a first worker')


def add_twin_args(p: argparse.ArgumentParser) -> None:
    """Add the controller params files, robot.yaml and sim.yaml options."""
    p.add_argument('--params', nargs='+', action='extend', default=[], metavar='FILE',
                   help='controller params YAML, later files override earlier ones '
                   '(default: config/hopping.yaml)')
    p.add_argument('--sim', default=None, metavar='SIM_YAML',
                   help='the twin (default: the shipped config/sim.yaml)')
    p.add_argument('--robot', default=None, metavar='ROBOT_YAML',
                   help='robot geometry (default: the shipped config/robot.yaml)')


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'sweep', help='closed-loop twin runs over a parameter grid x seeds, on Dask',
        description='Run the ROS-free closed loop for every point of a parameter grid and '
        'every seed, in parallel on a Dask cluster, and write OUT/results.csv, '
        'OUT/results.json and plots. Results do not depend on the workers.')
    add_twin_args(p)
    p.add_argument('--set', dest='sets', action='append', default=[],
                   metavar='KEY=V1,V2,...',
                   help='sweep a controller parameter (NODE.PARAM, e.g. '
                   'balance_generator.k_py=0.2,0.2865) or a twin key (sim.KEY, e.g. '
                   'sim.trampoline.stiffness=3000,4000); repeatable: the grid is the product')
    p.add_argument('--seeds', type=int, default=1, metavar='N', help='seeds 0..N-1 per point')
    p.add_argument('--duration', type=float, default=10.0, metavar='S',
                   help='simulated seconds per run')
    p.add_argument('--skip', type=float, default=2.0, metavar='S',
                   help='the metrics skip the first S seconds (start-up)')
    p.add_argument('--push', action='append', default=[], metavar='T,FX,FY,FZ,TX,TY,TZ,DUR',
                   help='external wrench on the body from T for DUR s (world frame, N and '
                   'N m, at every physics step); repeatable')
    p.add_argument('--kick', type=float, default=0.0, metavar='RAD',
                   help='pitch kick at the first flight after 3 s')
    p.add_argument('--graph', action='store_true',
                   help='run each point through the full node graph (trampoline run --mode '
                   'sim in a subprocess, one ROS_DOMAIN_ID per worker, LOCALHOST discovery) '
                   'instead of the in-process closed loop: about 5x slower; no --push/--kick')
    p.add_argument('--domain-base', type=int, default=None, metavar='D',
                   help='--graph: worker i uses ROS_DOMAIN_ID 1 + (D + i) mod 100 (default 40)')
    add_cluster_args(p)
    p.add_argument('--out', default='sweep_out', metavar='DIR', help='output directory')
    p.add_argument('--no-plot', action='store_true', help='skip the plots')
    p.set_defaults(func=run)


def error(msg: str, prog: str = PROG) -> int:
    """Print the one-line error and return exit code 2."""
    print(f'{prog}: error: {msg}', file=sys.stderr)
    return 2


def check_cluster_args(args) -> None:
    """Raise ValueError on a bad ``--workers``, ``--scheduler`` or ``--connect-timeout``."""
    from ..sweep.cluster import ADDRESS
    if args.workers is not None and args.workers < 1:
        raise ValueError(f'--workers must be >= 1, got {args.workers}')
    if args.scheduler is not None and not ADDRESS.match(args.scheduler):
        raise ValueError(f'--scheduler {args.scheduler!r}: expected tcp://HOST:PORT')
    check_positive('--connect-timeout', args.connect_timeout)


def check_positive(name: str, v: float) -> None:
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f'{name} must be a positive number, got {v}')


def load_base(args):
    """Return the resolved controller parameters, the sim.yaml document and the robot."""
    from ..core.robot import load_robot_config
    from ..sim.closed_loop import controller_params
    from ..sim.config import load_sim_doc, sim_config_from_doc
    files = args.params or [str(config_path('hopping.yaml'))]
    for f in files:
        if not Path(f).is_file():
            raise ValueError(f'--params {f}: no such file')
    params = controller_params(files)
    doc, where = load_sim_doc(args.sim)
    sim_config_from_doc(doc, where)
    robot = load_robot_config(args.robot)
    return files, params, doc, robot


class Progress:
    """A progress bar on a terminal; one line per finished run otherwise."""

    def __init__(self, total: int, stream=None):
        self.total = total
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.done = 0
        self.failed = 0
        self.t0 = time.monotonic()

    def update(self, label: str, text: str, failed: bool) -> None:
        self.done += 1
        self.failed += int(failed)
        el = time.monotonic() - self.t0
        if self.tty:
            width = 30
            n = int(width * self.done / max(self.total, 1))
            self.stream.write(f'\r[{"#" * n}{"." * (width - n)}] {self.done}/{self.total} '
                              f'({self.failed} failed) {el:.0f} s ')
            if self.done == self.total:
                self.stream.write('\n')
        else:
            self.stream.write(f'[{self.done}/{self.total}] {label}: {text}\n')
        self.stream.flush()


def run(args) -> int:
    from ..sim.closed_loop import Push
    from ..sweep import cluster, grid, plots, runner
    try:
        check_positive('--duration', args.duration)
        if not (math.isfinite(args.skip) and args.skip >= 0):
            raise ValueError(f'--skip must be >= 0, got {args.skip}')
        if args.seeds < 1:
            raise ValueError(f'--seeds must be >= 1, got {args.seeds}')
        if not math.isfinite(args.kick):
            raise ValueError('--kick must be finite')
        pushes = tuple(Push.parse(p) for p in args.push)
        if args.graph and (pushes or args.kick):
            raise ValueError('--push and --kick exist only in the closed loop, not with --graph')
        if args.domain_base is not None and not (args.graph and args.domain_base >= 0):
            raise ValueError('--domain-base needs --graph and a value >= 0')
        if args.graph and args.robot and not Path(args.robot).is_file():
            raise ValueError(f'--robot {args.robot}: no such file')
        check_cluster_args(args)
        files, params, doc, robot = load_base(args)
        keys = [grid.parse_set(s, doc) for s in args.sets]
        grid.check_unique(keys)
    except ValueError as exc:
        return error(str(exc))
    sweep = runner.Sweep(keys, list(range(args.seeds)), params, doc, robot, args.duration,
                         args.skip, pushes, args.kick)
    tasks = sweep.tasks()
    out = Path(args.out)
    progress = Progress(len(tasks))
    print(f'{PROG}: {len(sweep.grid)} points x {args.seeds} seeds = {len(tasks)} runs of '
          f'{args.duration:g} s', file=sys.stderr)

    def on_result(n, result):
        task = tasks[n]
        row = sweep.add(n, task, result)
        label = ' '.join(f'{c}={row[c]}' for c in sweep.columns) or 'base'
        label = f'point {task.index} ({label}) seed {task.seed}'
        if row['error']:
            text = f'error: {row["error"]}'
        else:
            text = (f'stance {row["stance_s"]:.3f} s flight {row["flight_s"]:.3f} s '
                    f'2-leg {row["two_leg_landings"]} tipped {row["tipped"]}')
        progress.update(label, text, bool(row['error']))

    t0 = time.monotonic()
    try:
        with cluster.dask_client(args.workers, args.scheduler,
                                 args.connect_timeout) as client:
            n_workers = cluster.worker_count(client)
            t_ready = time.monotonic()
            fn = runner.run_task
            if args.graph:
                robot_path = str(Path(args.robot).resolve()) if args.robot else None
                fn = functools.partial(runner.run_graph_task, robot_path=robot_path,
                                       domain_base=args.domain_base
                                       if args.domain_base is not None
                                       else runner.GRAPH_DOMAIN_BASE)
            cancelled = cluster.run_tasks(client, fn, tasks,
                                          sweep.keys_for_dask(uuid.uuid4().hex[:12]),
                                          on_result)
            t_end = time.monotonic()
    except cluster.ClusterError as exc:
        return error(str(exc))
    meta = {'command': 'trampoline ' + ' '.join(sys.argv[1:]) if sys.argv else PROG,
            'params': files, 'sim': args.sim or str(config_path('sim.yaml')),
            'robot': args.robot or str(config_path('robot.yaml')),
            'duration_s': args.duration, 'metrics_from_s': args.skip,
            'pushes': [p.__dict__ for p in pushes], 'kick_pitch_rad': args.kick,
            'graph': bool(args.graph), 'workers': n_workers,
            'scheduler': args.scheduler or 'local',
            'startup_s': round(t_ready - t0, 3), 'runs_wall_s': round(t_end - t_ready, 3),
            'cancelled': cancelled}
    csv_path, json_path = runner.write_results(sweep, out, meta)
    rows = sweep.table()
    failed = sum(1 for r in rows if r['error'])
    pngs = [] if args.no_plot else plots.plot_sweep(rows, keys, sweep.columns, sweep.grid, out)
    if cancelled:
        print(f'{PROG}: interrupted: {cancelled} runs cancelled, {len(rows)} finished rows '
              f'kept in {csv_path}', file=sys.stderr)
        return 130
    print(f'{len(rows)} runs ({failed} failed) on {n_workers} workers in '
          f'{t_end - t_ready:.1f} s (+{t_ready - t0:.1f} s cluster start-up)')
    print(f'wrote {csv_path}, {json_path}' + ''.join(f', {p}' for p in pngs))
    return 1 if failed == len(rows) and rows else 0
