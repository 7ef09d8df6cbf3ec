"""
``trampoline run``: start the whole graph for the twin or the robot, from YAML presets.

All nodes run in one process on one executor by default; ``--separate-processes`` starts
one process per node instead (real DDS between them, as on a robot plus a base station
sharing a ROS_DOMAIN_ID). Ctrl-C (or ``--duration``) stops everything cleanly, finishes the
bag and prints a summary next to the paper's numbers.
"""
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Dict, List

from ..core import params as core_params
from ..ros import dds_profile

CONTROLLER = ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux')
DRIVERS = {'sim': ('sim_bridge',),
           'hardware': ('imu_driver', 'foot_switch_driver', 'servo_bus_driver')}
CLASSES = {
    'gait_generator': 'GaitGenerator', 'balance_generator': 'BalanceGenerator',
    'motion_generator': 'MotionGenerator', 'foot_mux': 'FootMux', 'sim_bridge': 'SimBridge',
    'imu_driver': 'ImuDriver', 'foot_switch_driver': 'FootSwitchDriver',
    'servo_bus_driver': 'ServoBusDriver', 'mcap_recorder': 'McapRecorder',
    'state_publisher': 'StatePublisher',
}
#: GIL switch interval while the graph runs: Python's default, 5 ms (one tick), set
#: explicitly (0.5 ms did not change the realtime twin's missed ticks: docs/PERFORMANCE.md).
SWITCH_INTERVAL_S = 0.005
#: foot_mux counters copied into the summary (its own key, the summary's name): the
#: watchdog's skipped checks after a stall of the process, and the stale verdicts taken
#: back because the input was in the mux's queue
MUX_KEPT = (('stalls', 'mux_stalls'), ('stale_averted', 'mux_stale_averted'))
#: The paper's hopping numbers (SPEC section 7) printed beside the twin's.
PAPER = {
    'stance_s': ('about 0.10 s', 0.10), 'flight_s': ('about 0.25 s', 0.25),
    'hop_height_m': ('up to 0.075 m (Fig. 12)', 0.075),
    'two_leg_landings': ('none with balance on', 0), 'tipped': ('no', False),
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'run', help='start the node graph (twin or robot)',
        description='Start the whole node graph for the twin (sim) or the robot (hardware).')
    p.add_argument('--mode', choices=('sim', 'hardware'), required=True)
    p.add_argument('--params', action='append', default=[], metavar='FILE',
                   help='ROS params YAML (repeatable; later files override earlier ones)')
    p.add_argument('--duration', type=float, default=None, metavar='S',
                   help='stop after S seconds (simulated seconds in sim mode)')
    p.add_argument('--record', metavar='PATH', help='record an MCAP bag (x.mcap or dir/)')
    p.add_argument('--summary-json', metavar='PATH', help='write the run summary as JSON')
    p.add_argument('--plot', metavar='PNG', help='plot pitch and the on-ground indicator '
                   '(like Fig. 10 of the paper) from the recorded bag')
    p.add_argument('--separate-processes', action='store_true',
                   help='one process per node instead of one process for all (to '
                   'debug a node; on the robot keep the one process: separate ones '
                   'took 1.4-4x its CPU in the bench runs here and latched at times at '
                   'start-up and when a process joined, docs/PERFORMANCE.md)')
    p.add_argument('--gui', action='store_true', help='sim: open the pybullet window')
    p.add_argument('--realtime', action='store_true', help='sim: pace to the wall clock')
    p.add_argument('--settle', type=float, default=5.0, metavar='S',
                   help='the summary skips the first S seconds (the hop height builds up '
                   'over the first hops); the whole record still decides tipped')
    p.add_argument('--quiet', action='store_true', help='no live status line')
    p.add_argument('--rt-priority', type=int, metavar='N', default=None,
                   help='ask for SCHED_FIFO priority N (1-99) for the graph (every node '
                   'process with --separate-processes; the recorder keeps the default); '
                   'a clear warning when the OS refuses')
    p.add_argument('--cpus', metavar='LIST', default=None,
                   help='pin the graph to these CPUs (e.g. 1 or 0,1)')
    from . import graph
    graph.add_foxglove_argument(p)
    p.set_defaults(func=run)


def _check_args(args) -> List[str]:
    files = []
    for f in args.params:
        path = Path(f)
        if not path.is_file():
            raise ValueError(f'--params {f}: no such file')
        files.append(str(path.resolve()))
    core_params.validate_files(files)
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise ValueError(f'--settle must be >= 0 seconds, got {args.settle}')
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise ValueError(f'--duration must be a positive number of seconds, got {args.duration}')
    if args.plot and not args.record:
        raise ValueError('--plot needs --record (the plot is made from the bag)')
    if args.record:
        # ``dir/`` (or an existing directory) means a new rosbag2_<date> bag inside it:
        # name it here, so the recorder writes and the summary reads the same bag.
        from ..recording.writer import resolve_output
        path, is_dir = resolve_output(args.record)
        if is_dir:
            args.record = str(path)
    from ..ros import realtime
    if args.rt_priority is not None:
        realtime.check_priority(args.rt_priority)
    if args.cpus is not None:
        realtime.parse_cpus(args.cpus)
    return files


def _node_names(args) -> List[str]:
    """
    Return the graph this run starts (the launch files' list, cli/graph.py).

    ``state_publisher`` (URDF, TF and the Fig. 10 helper topics) is for viewers: it runs
    when something records or serves the graph (``--record``, ``--foxglove``); a plain
    run is the control loop alone (it costs two deliveries and two publishes per tick).
    """
    from . import graph
    names = graph.node_names(args.mode, bool(args.record))
    if not (args.record or getattr(args, 'foxglove', None) is not None):
        names = [n for n in names if n != 'state_publisher']
    return names


def _overrides(name: str, args) -> Dict[str, object]:
    """Parameters ``trampoline run`` sets on top of the params files."""
    out: Dict[str, object] = {}
    if args.mode == 'sim' and name != 'sim_bridge':
        out['use_sim_time'] = True
    if name == 'sim_bridge':
        if args.duration is not None and not args.separate_processes:
            # The twin stops stepping at exactly --duration (the run loop checks between
            # spin slices, which would overshoot by a slice).
            out['max_duration'] = float(args.duration)
        if args.separate_processes:
            # 3 generators + the mux + this process's monitor (+ the recorder) must be
            # connected before tick 0, or the summary misses the start; a larger value
            # from the params files (a longer hold before tick 0) is kept.
            own = core_params.load_params(args.params, name)['min_imu_subscribers']
            out['min_imu_subscribers'] = max(5 + (1 if args.record else 0), int(own))
        if args.gui:
            out['gui'] = True
        if args.realtime:
            out['realtime'] = True
    if name == 'mcap_recorder':
        out['output'] = args.record
    return out


def run(args) -> int:
    try:
        files = _check_args(args)
    except ValueError as exc:
        print(f'trampoline run: error: {exc}', file=sys.stderr)
        return 2
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # decided again now that the range is set: this process and its children share it
    if not dds_profile.apply_or_report('trampoline run'):
        return 2
    # Driver threads (serial readers, the servo bus loop) share the GIL with the executor;
    # a thread that wants it waits at most the switch interval for the holder to let go.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    from . import graph
    fox = graph.start_foxglove(args, files)
    try:
        if args.separate_processes:
            return _run_processes(args, files)
        from ..ros import realtime
        realtime.apply_and_report(args.rt_priority,
                                  realtime.parse_cpus(args.cpus) if args.cpus else None,
                                  'trampoline run: ')
        return _run_in_process(args, files)
    finally:
        graph.stop_foxglove(fox)


# -- one process -------------------------------------------------------------------------
def _run_in_process(args, files: List[str]) -> int:
    import importlib

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    from ..ros.diagnostics import publish_final
    from ..ros.spin import freeze_startup_objects, make_executor, share_sim_clock, Spinner
    from ..ros.tick_node import share_inputs

    ros_args = ['--ros-args'] + [a for f in files for a in ('--params-file', f)]
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    nodes: Dict[str, object] = {}
    executor = None
    t_wall0 = time.monotonic()
    steady_late = _SteadyLate(args.settle)
    rc = 0
    try:
        for name in _node_names(args):
            module = importlib.import_module(f'trampoline_quadruped.nodes.{name}')
            cls = getattr(module, CLASSES[name])
            overrides = [Parameter(k, value=v) for k, v in _overrides(name, args).items()]
            nodes[name] = cls(context=ctx, cli_args=ros_args, parameter_overrides=overrides)
        if 'mcap_recorder' in nodes:
            # record this process's topics from their publishers, not through the middleware
            nodes['mcap_recorder'].tap(nodes.values())
        monitor = _monitor(ctx, args)
        share_sim_clock(list(nodes.values()) + [monitor])
        share_inputs(nodes.values())            # one IMU / contacts dispatch for the three
        executor = make_executor(ctx)
        for n in list(nodes.values()) + [monitor]:
            executor.add_node(n)
        bridge = nodes.get('sim_bridge')
        status = _Status(args, monitor, nodes)
        spinner = Spinner(executor, monitor)
        freeze_startup_objects()
        while ctx.ok() and not stop.is_set():
            spinner.spin()
            status.maybe_print()
            steady_late.poll(monitor, nodes)
            if args.duration is not None and \
                    _elapsed(args, t_wall0, monitor, bridge) >= args.duration:
                break
    except (ValueError, FileNotFoundError, OSError, ParameterException) as exc:
        print(f'\ntrampoline run: error: {exc}', file=sys.stderr)
        rc = 2
    except KeyboardInterrupt:
        pass
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        extra = None
        if nodes and rc == 0:
            extra = _extra_in_process(nodes, t_wall0)
            extra['late_ticks_steady'] = steady_late.steady(extra['late_ticks'])
            # when each late tick of the steady part happened (monotonic ns)
            since = steady_late.base_mono_ns
            extra['late_tick_mono_ns'] = [t for t in nodes['foot_mux'].late_mono_ns
                                          if since is None or t >= since]
        # Every node's last status, then the recorder last: what the drivers' threads
        # publish until they stop is recorded, and these statuses with it.
        publish_final(nodes.values())
        order = [n for n in reversed(list(nodes)) if n != 'mcap_recorder'] + [
            n for n in nodes if n == 'mcap_recorder']
        for name in order:
            close = getattr(nodes[name], 'close', None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # noqa: BLE001 - report, keep closing the rest
                    print(f'trampoline run: {name}: close failed: {exc}', file=sys.stderr)
        if executor is not None:
            executor.shutdown()
        for n in nodes.values():
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
    if extra is not None:
        if 'mcap_recorder' in nodes:
            extra['bag_dropped'] = int(nodes['mcap_recorder'].dropped)
            extra.update(_bag_ticks(args.record, extra.get('sim_ticks')))
        return _report(args, _summarise(args, _series(args, monitor), extra))
    return rc


def _bag_ticks(path: str, sim_ticks) -> dict:
    """Return how many of the twin's ticks the bag lacks (each tick is one /imu/data)."""
    if sim_ticks is None:
        return {}
    from ..recording.reader import bag_info
    from ..ros.qos import IMU
    try:
        got = bag_info(path).topics.get(IMU)
    except (OSError, ValueError) as exc:
        print(f'trampoline run: cannot read {path}: {exc}', file=sys.stderr)
        return {}
    return {'bag_missing_ticks': max(0, int(sim_ticks) - (got.count if got else 0))}


def _series(args, monitor):
    """Return the series the summary is measured on: the bag when recording, else live."""
    if args.record:
        from ..recording.timeseries import load_timeseries
        s = load_timeseries(args.record)
        return s.t, s.contacts, s.rpy
    return monitor.series()


def _elapsed(args, t_wall0: float, monitor, bridge=None) -> float:
    """
    Return the time run so far.

    Simulated seconds in sim mode (the bridge's, else the last IMU stamp the monitor saw),
    wall seconds on hardware.
    """
    if args.mode != 'sim':
        return time.monotonic() - t_wall0
    if bridge is not None:
        return bridge.sim_time_s
    return monitor.imu[-1][0] * 1e-9 if monitor.imu else 0.0


def _monitor(ctx, args):
    """Make the run's observer node (sim time in sim mode)."""
    from rclpy.parameter import Parameter

    from ..ros.monitor import RunMonitor
    return RunMonitor(context=ctx, parameter_overrides=[
        Parameter('use_sim_time', value=args.mode == 'sim')])


class _Status:
    """One live status line (stderr, once a second): tick rate, late ticks, contacts, pitch."""

    def __init__(self, args, monitor, nodes):
        self.args, self.monitor, self.nodes = args, monitor, nodes
        self.next = time.monotonic() + 1.0

    def maybe_print(self) -> None:
        if self.args.quiet or time.monotonic() < self.next:
            return
        self.next = time.monotonic() + 1.0
        m = self.monitor
        mux = self.nodes.get('foot_mux')
        late = _late_ticks(m, self.nodes)
        safe = ' SAFE STANCE' if mux is not None and mux.core.latched else ''
        c = ''.join(leg if on else '--' for leg, on in
                    zip(('LF', 'RF', 'LH', 'RH'), m.latest_contacts))
        t = m.imu[-1][0] * 1e-9 if m.imu else 0.0
        line = (f't {t:7.2f} s | ticks {m.tick_rate():6.1f}/s | late {late} | '
                f'contacts {c} | pitch {math.degrees(m.last_pitch):+6.1f} deg{safe}')
        sys.stderr.write('\r' + line.ljust(90))
        sys.stderr.flush()


def _late_ticks(monitor, nodes):
    """foot_mux's late ticks so far: its counter in this process, else its /diagnostics."""
    mux = nodes.get('foot_mux')
    if mux is not None:
        return int(mux.assembler.counters['late_ticks'])
    v = monitor.diag_value('foot_mux', 'assembler_late_ticks')
    return int(float(v)) if v is not None else None


class _SteadyLate:
    """
    The late-tick count at the end of ``--settle`` (the summary's steady part begins).

    The time is the summary's own: the IMU stamps the monitor has seen, from the first
    one. In one process the mux's counter is read once they span ``--settle``; with
    separate processes, the first foot_mux /diagnostics value after that (sent once a
    second), so the count may start up to a second after the steady samples do.
    ``late_ticks_steady`` in the summary is the run's count minus this one.
    """

    def __init__(self, settle_s: float):
        self.settle_s = settle_s
        self.base = None
        self.base_mono_ns = None

    def poll(self, monitor, nodes) -> None:
        imu = monitor.imu
        if self.base is None and imu and (imu[-1][0] - imu[0][0]) * 1e-9 >= self.settle_s:
            self.base = _late_ticks(monitor, nodes)
            if self.base is not None:
                self.base_mono_ns = time.monotonic_ns()

    def steady(self, total):
        if total is None or self.base is None:
            return None
        return int(total) - int(self.base)


def _extra_in_process(nodes, t_wall0) -> dict:
    """Counters read straight from the nodes of this process."""
    bridge = nodes.get('sim_bridge')
    extra = {'wall_s': time.monotonic() - t_wall0}
    if bridge is not None:
        extra.update(rtf=float(bridge.rtf), missed_ticks=int(bridge.missed_ticks),
                     late_steps=int(bridge.late_steps),
                     sim_ticks=int(bridge.ticks), tipped_truth=bool(bridge.tipped),
                     sim_time_s=float(bridge.sim_time_s))
    servo = nodes.get('servo_bus_driver')
    if servo is not None:
        # the servo driver's own latch (torque off: a command timeout, the bus silent, a
        # hardware error), which stops the robot as the mux's safe stance does
        latches = int(servo.supervisor.latches)
        extra.update(torque_latches=latches,
                     torque_reason=servo.supervisor.reason if latches else '',
                     torque_latch_mono_ns=servo.supervisor.first_latch_mono_ns)
    mux = nodes['foot_mux']
    extra.update(late_ticks=int(mux.assembler.counters['late_ticks']),
                 safe_stance=bool(mux.core.latched), safe_reason=mux.core.reason,
                 safe_since_mono_ns=mux.core.latched_mono_ns,
                 **{name: int(mux.counters[key]) for key, name in MUX_KEPT},
                 mux_counters={**mux.assembler.counters, **mux.core.counters,
                               **mux.counters})
    return extra


def _summarise(args, series, extra) -> dict:
    """Metrics of the steady part (after ``--settle``), plus the whole record under 'all'."""
    from ..analysis.metrics import compute_metrics
    t, c, rpy = series
    out = {'mode': args.mode, 'params': args.params, 'samples': int(len(t))}
    if len(t) >= 2:
        whole = {k: _jsonable(v) for k, v in compute_metrics(t, c, rpy).items()}
        start = t[0] + args.settle
        steady = t >= start
        if t[-1] - start < 2.0 - 0.01:            # too short to skip the build-up (the last
            # sample is one tick before --duration, which the twin now stops at exactly)
            steady[:] = True
            start = t[0]
        m = compute_metrics(t[steady], c[steady], rpy[steady])
        out['samples_steady'] = int(steady.sum())
        out.update({k: _jsonable(v) for k, v in m.items()})
        out['tipped'] = bool(whole['tipped'])
        out['all'] = whole
        out['summary_from_s'] = float(start - t[0])
        out['duration_s'] = float(t[-1] - t[0])
    out.update(extra)
    if out.get('summary_from_s') == 0.0 and out.get('late_ticks') is not None:
        out['late_ticks_steady'] = out['late_ticks']    # too short to skip: all is steady
    if 'tipped_truth' in out:
        out['tipped'] = bool(out.get('tipped', False) or out['tipped_truth'])
    return out


def _jsonable(v):
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, 'tolist'):
        return v.tolist()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def _report(args, summary: dict) -> int:
    sys.stderr.write('\n')
    rows = [
        ('hops', summary.get('hops'), ''),
        ('mean stance', summary.get('stance_s'), PAPER['stance_s'][0]),
        ('mean flight', summary.get('flight_s'), PAPER['flight_s'][0]),
        ('hop height g t_f^2/8', summary.get('hop_height_m'), PAPER['hop_height_m'][0]),
        ('pitch max / RMS', _pair(summary, 'pitch_max_rad', 'pitch_rms_rad'),
         'stable, periodic'),
        ('roll max / RMS', _pair(summary, 'roll_max_rad', 'roll_rms_rad'),
         'small by itself'),
        ('two-leg landings', summary.get('two_leg_landings'),
         PAPER['two_leg_landings'][0]),
        ('tipped', summary.get('tipped'), PAPER['tipped'][0]),
        ('real-time factor', summary.get('rtf'), ''),
        ('missed ticks', summary.get('missed_ticks'), ''),
        ('late mux ticks', _late_pair(summary), ''),
    ]
    if summary.get('late_steps'):
        rows.append(('realtime late steps', summary.get('late_steps'), ''))
    print(f'\ntrampoline run --mode {args.mode}: {summary.get("duration_s", 0.0):.1f} s, '
          f'{summary.get("samples", 0)} ticks; summary from '
          f't = {summary.get("summary_from_s", 0.0):.1f} s (hop build-up skipped)')
    print(f'  {"":24s} {"this run":>18s}   paper')
    for label, value, paper in rows:
        print(f'  {label:24s} {_fmt(value):>18s}   {paper}')
    if summary.get('safe_stance'):
        print(f'  SAFE STANCE latched: {summary.get("safe_reason")}')
    if summary.get('torque_latches'):
        print(f'  TORQUE OFF latched: {summary.get("torque_reason")}')
    # the Fast DDS profile this process and its children started with (None: Fast DDS's)
    summary['dds_profile'] = os.environ.get(dds_profile.PROFILE_VAR) or None
    if args.summary_json:
        Path(args.summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.summary_json).write_text(json.dumps(summary, indent=2, sort_keys=True))
        print(f'  summary: {args.summary_json}')
    if args.record:
        dropped, missing = summary.get('bag_dropped'), summary.get('bag_missing_ticks')
        notes = ([f'{dropped} messages dropped'] if dropped else []) + (
            [f'{missing} ticks missing'] if missing else [])
        print(f'  bag: {args.record}' + (f' ({"; ".join(notes)})' if notes else ''))
    if args.plot:
        try:
            from ..analysis.bag_plots import plot_fig10
            plot_fig10(args.record, args.plot)
            print(f'  plot: {args.plot}')
        except Exception as exc:  # noqa: BLE001 - the run itself succeeded
            print(f'  plot failed: {exc}', file=sys.stderr)
            return 1
    return 0


def _late_pair(summary):
    """Format the late ticks of the whole run, and of the steady part when known."""
    total, steady = summary.get('late_ticks'), summary.get('late_ticks_steady')
    if total is None or steady is None:
        return total
    return f'{total} ({steady} steady)'


def _pair(summary, a, b):
    va, vb = summary.get(a), summary.get(b)
    if va is None or vb is None:
        return None
    return f'{math.degrees(va):.1f} / {math.degrees(vb):.1f} deg'


def _fmt(v) -> str:
    if v is None:
        return 'n/a'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return f'{v:.3f}'
    return str(v)


# -- one process per node ----------------------------------------------------------------
def _run_processes(args, files: List[str]) -> int:
    import rclpy
    from ..ros.spin import make_executor, Spinner

    procs: Dict[str, subprocess.Popen] = {}
    stop = threading.Event()
    old = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    monitor = _monitor(ctx, args)
    executor = make_executor(ctx)
    executor.add_node(monitor)
    t_wall0 = time.monotonic()
    steady_late = _SteadyLate(args.settle)
    rc = 0
    try:
        names = _node_names(args)
        # Drivers last: the twin starts stepping once the controller answers, so the
        # controller (and this monitor) must be discovered first or its first ticks are lost.
        names = names[len(DRIVERS[args.mode]):] + list(DRIVERS[args.mode])
        for name in names:
            if name in DRIVERS[args.mode] and not _wait_graph(executor, monitor, stop):
                break
            procs[name] = subprocess.Popen(_node_cmd(name, files, args),
                                           start_new_session=True)
        t_wall0 = time.monotonic()                 # --duration counts from here
        status = _Status(args, monitor, {})
        spinner = Spinner(executor, monitor)
        while ctx.ok() and not stop.is_set():
            spinner.spin()
            status.maybe_print()
            steady_late.poll(monitor, {})
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f'\ntrampoline run: {", ".join(dead)} exited '
                      f'(code {procs[dead[0]].returncode}); stopping', file=sys.stderr)
                rc = 1
                break
            if args.duration is not None and \
                    _elapsed(args, t_wall0, monitor) >= args.duration:
                break
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        wall_s = time.monotonic() - t_wall0
        # The children publish their last status as they stop (run_node): spin meanwhile,
        # so the summary has their counters at the end, not those of up to a second before.
        # The sensor sources stop first (no tick after them), the recorder last.
        # foot_mux's stall counters stay those sent before the stop: its process keeps
        # checking while the others exit and counts more (23 -> 29 and 3 -> 4 in two
        # hardware runs).
        monitor.sampling = False
        stop_ns = time.monotonic_ns()
        before = {name: monitor.diag_value('foot_mux', key) for key, name in MUX_KEPT}
        _stop_children(procs, (DRIVERS[args.mode], None, ('mcap_recorder',)),
                       lambda: executor.spin_once(timeout_sec=0.02), monitor)
        extra = {'wall_s': wall_s}
        for node, key, name in (('sim_bridge', 'ticks', 'sim_ticks'),
                                ('sim_bridge', 'missed_ticks', 'missed_ticks'),
                                ('sim_bridge', 'late_steps', 'late_steps'),
                                ('sim_bridge', 'rtf', 'rtf'),
                                ('foot_mux', 'assembler_late_ticks', 'late_ticks'),
                                ('foot_mux', 'latched', 'safe_stance'),
                                *(('foot_mux', key, name) for key, name in MUX_KEPT)):
            v = before[name] if name in before else monitor.diag_value(node, key)
            if v is not None:
                extra[name] = (v == 'True' if name == 'safe_stance' else
                               float(v) if name == 'rtf' else int(float(v)))
        if 'late_ticks' in extra:
            extra['late_ticks_steady'] = steady_late.steady(extra['late_ticks'])
        since = monitor.diag_value('foot_mux', 'latched_mono_ns')
        since = int(float(since)) if since else None
        if 'safe_stance' in extra:
            extra['safe_stance'] = _latched_in_run(extra['safe_stance'], since, stop_ns)
        latches = monitor.diag_value('servo_bus_driver', 'torque_latches')
        if latches is not None:
            # as the mux's: a latch at or after the stop is the stop's (the drivers stop as
            # one group, the IMU's may go first, and then no command comes for the servo
            # driver's timeout). Only the first latch's time is known: a latch in the run,
            # an ~/enable and one at the stop count as in the run
            first = monitor.diag_value('servo_bus_driver', 'torque_first_latch_mono_ns')
            first = int(float(first)) if first else None
            extra['torque_latches'] = (int(float(latches)) if _latched_in_run(
                float(latches) > 0, first, stop_ns) else 0)
            extra['torque_reason'] = (monitor.diag_value('servo_bus_driver', 'latch_reason')
                                      or '') if extra['torque_latches'] else ''
            extra['torque_latch_mono_ns'] = first if extra['torque_latches'] else None
        if extra.get('safe_stance'):
            # the reason, as in one process: foot_mux's ERROR message says it
            message = monitor.diag_value('foot_mux', '_message') or ''
            extra['safe_reason'] = message.split('SAFE STANCE: ', 1)[-1]
            extra['safe_since_mono_ns'] = since
        summary = _summarise(args, _series(args, monitor), extra)
        executor.shutdown()
        monitor.destroy_node()
        rclpy.try_shutdown(context=ctx)
    report = _report(args, summary)
    return rc or report


def _node_cmd(name: str, files: List[str], args) -> List[str]:
    """Command line of one node process (own session: we stop it, not the terminal)."""
    cmd = [sys.executable, '-m', f'trampoline_quadruped.nodes.{name}']
    if name != 'mcap_recorder':
        if args.rt_priority is not None:
            cmd += ['--rt-priority', str(args.rt_priority)]
        if args.cpus:
            cmd += ['--cpus', args.cpus]
    cmd += ['--ros-args', '-r', f'__node:={name}']
    for f in files:
        cmd += ['--params-file', f]
    for k, v in _overrides(name, args).items():
        cmd += ['-p', f'{k}:={_ros_arg(v)}']
    return cmd


def _wait_graph(executor, monitor, stop, timeout_s: float = 30.0) -> bool:
    """Wait until the controller's topics are visible from here (discovery has happened)."""
    from ..ros.qos import BALANCE_OFFSETS, FOOT_POSITIONS, GAIT_FEET, MOTION_OFFSETS
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not stop.is_set():
        if all(monitor.count_publishers(t) > 0 for t in
               (GAIT_FEET, BALANCE_OFFSETS, MOTION_OFFSETS, FOOT_POSITIONS)):
            return True
        executor.spin_once(timeout_sec=0.05)
    return not stop.is_set()


def _ros_arg(v) -> str:
    if isinstance(v, bool):
        return 'true' if v else 'false'
    return str(v)


def _latched_in_run(latched: bool, since_ns, stop_ns: int) -> bool:
    """
    Tell whether foot_mux's last status reports a latch of the run, not of its stop.

    With separate processes the IMU and contacts stop before the mux (the sources first),
    and the mux's last status, sent as it stops, reports the stale input it then saw
    ("imu stale (38 ms > 30 ms)" in a hardware run). A latch at or after ``stop_ns`` (the
    same host's monotonic clock as the mux's ``latched_mono_ns``) is the stop's.
    """
    return bool(latched) and (since_ns is None or since_ns < stop_ns)


#: how long to wait, after a group of children has exited, for the last status of each
FINAL_STATUS_WAIT_S = 1.0


def _stop_children(procs: Dict[str, subprocess.Popen], groups, spin, monitor,
                   timeout_s: float = 10.0) -> None:
    """
    SIGINT the children group by group, then SIGTERM / SIGKILL the ones that hang.

    ``groups``: node names stopped together, one group after the other (``None`` for the
    rest). ``spin`` is called while they stop (this process's executor), so what they
    publish as they stop reaches ``monitor``; after a group has exited the spin goes on
    until each of its nodes' last status has come in (at most
    :data:`FINAL_STATUS_WAIT_S`).
    """
    named = {n for g in groups if g is not None for n in g}
    for g in groups:
        group = [n for n in procs if (n not in named if g is None else n in g)]
        if group:
            _stop_group({n: procs[n] for n in group}, timeout_s, spin, monitor)


def _stop_group(procs: Dict[str, subprocess.Popen], timeout_s: float, spin,
                monitor) -> None:
    seen = {n: monitor.diag_counts.get(n, 0) for n in procs}
    for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0),
                      (signal.SIGKILL, 3.0)):
        alive = [p for p in procs.values() if p.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + wait
        while spin is not None and sig == signal.SIGINT and time.monotonic() < end and \
                any(p.poll() is None for p in alive):
            try:
                spin()
            except Exception:  # noqa: BLE001 - stopping; the summary does without
                spin = None
        for p in alive:
            try:
                p.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    # each node's last status, sent as it stopped, may still be queued here
    end = time.monotonic() + FINAL_STATUS_WAIT_S
    while spin is not None and time.monotonic() < end and \
            any(monitor.diag_counts.get(n, 0) <= seen[n] for n in procs):
        try:
            spin()
        except Exception:  # noqa: BLE001 - stopping; the summary does without
            break
