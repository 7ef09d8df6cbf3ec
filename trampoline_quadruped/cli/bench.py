"""
``trampoline bench``: where the 5 ms tick goes, against a bare rclpy baseline, in one run.

Sections (all figures from one run on one machine, so every figure is also a ratio):

- ``baseline``: a bare rclpy graph with the controller graph's topology (a 200 Hz source
  of Imu + JointState, three relays, a mux relay, a sink; typed messages, the project's
  executor), in one process and one process per node: latency p50 / p99 / max.
- ``controller``: the real gait, balance, motion generators and foot_mux fed by the same
  source: latency from the source stamp to ``/foot_positions``, late mux ticks, and the
  ratio to the baseline, both layouts.
- ``hardware``: ``trampoline run --mode hardware`` against the simulated devices (in their
  own process), one process and separate processes: late ticks, latches, CPU % per
  process from /proc; beside it the bare floor of the one-process layout on the same
  devices (``cli/bench_hw_bare.py``: the same ports, topics, nodes, threads and timers,
  none of the work), CPU % per thread.
- ``twin``: lockstep real-time factor through the graph with and without the recorder
  and in separate processes, the realtime twin (recorder and teleop_keyboard running),
  the ROS-free closed loop, physics alone (pybullet stepping with a fixed command), and
  the bare lockstep loop (one lockstep tick's messages through bare rclpy nodes).
- ``recorder``: the highest message rate the recorder sustains with zero loss.

JSON keys are documented in docs/PERFORMANCE.md. Nothing here asserts: it measures.
"""
import datetime
import fcntl
import json
import os
from pathlib import Path
import platform
import pty
import signal
import subprocess
import sys
import tempfile
import termios
import time
from typing import Dict, List, Optional, Sequence, Tuple

from .bench_sched import after_stall, machine_stall_near
from ..ros import dds_profile

ROOT = Path(__file__).resolve().parents[2]
SECTIONS = ('baseline', 'controller', 'hardware', 'twin', 'recorder')
CONTROLLER = ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux')
#: seconds per measurement: (quick, full)
SECONDS = {
    'latency': (3.0, 20.0), 'hardware': (6.0, 60.0), 'hardware_bare': (2.0, 20.0),
    'lockstep': (6.0, 20.0),
    'realtime': (6.0, 60.0), 'closed_loop': (5.0, 20.0), 'physics': (2.0, 10.0),
    'recorder': (1.5, 10.0), 'sched': (2.0, 30.0),
}
#: the latency run's graph is connected once this many samples came through it (the
#: settle follows)
CONNECTED_SAMPLES = 20
#: how long the latency run waits after the first samples came through node processes
SETTLE_SEPARATE_S = 4.0
#: the scheduling-latency probe (cli/bench_sched.py): SCHED_FIFO priority, period alone /
#: beside a timed run (2 ms there: half the wake-ups to take from the graph's cores)
SCHED_PRIORITY = 50
SCHED_PERIOD_MS = (1.0, 2.0)
#: hardware runs: late ticks count from this long after the first IMU sample (the drivers
#: start last in separate processes; about where the CPU window starts in both layouts)
HARDWARE_SETTLE_S = 3.0
RECORDER_RATES_HZ = (200.0, 400.0, 800.0, 1600.0)
#: the issue's targets on a 2-core machine: name -> (description, comparison, value)
TARGETS = {
    'hardware_one_latches': ('hardware, one process: latches', '==', 0),
    'hardware_one_late_pct': ('hardware, one process: late ticks %', '<=', 0.1),
    'hardware_one_cpu_pct': ('hardware, one process: drivers + controller CPU % of a core',
                             '<=', 40.0),
    'hardware_separate_latches': ('hardware, separate processes: latches', '==', 0),
    'hardware_separate_late_pct': ('hardware, separate processes: late ticks %', '<=', 0.1),
    'hardware_separate_cpu_pct': ('hardware, separate processes: drivers + controller CPU %',
                                  '<=', 40.0),
    'realtime_rtf': ('realtime twin (recorder, teleop): real-time factor', '>=', 0.99),
    'realtime_missed_pct': ('realtime twin: missed ticks %', '<=', 0.1),
    'realtime_flight_diff_pct': ('realtime twin: flight vs lockstep, %', '<=', 5.0),
    'realtime_two_leg_landings': ('realtime twin: two-leg landings', '==', 0),
    'lockstep_one_rtf': ('lockstep twin, one process: RTF', '>=', 3.0),
    'lockstep_recorder_rtf': ('lockstep twin, one process + recorder: RTF', '>=', 2.5),
    'lockstep_separate_rtf': ('lockstep twin, separate processes: RTF', '>=', 1.5),
    'controller_p99_ratio_one': ('controller p99 / baseline p99, one process', '<=', 1.5),
    'closed_loop_rtf': ('closed loop without ROS: RTF', '>=', 8.0),
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        'bench', help='measure the control tick against a bare rclpy baseline',
        description=__doc__.split('\n')[1])
    p.add_argument('--quick', action='store_true',
                   help='short runs (about 2 minutes: 108-113 s on a 2-core VM)')
    p.add_argument('--json', metavar='PATH', help='write every figure as JSON (- = standard '
                   'output)')
    p.add_argument('--markdown', metavar='PATH',
                   help='write the figures as the Markdown tables of docs/PERFORMANCE.md '
                   '(- = standard output)')
    p.add_argument('--only', metavar='SECTION[,SECTION]',
                   help=f'run only these sections ({", ".join(SECTIONS)})')
    p.set_defaults(func=run)


# -- small helpers -------------------------------------------------------------------------
class Progress:
    """One live progress line on stderr."""

    def __init__(self, total: int):
        self.total, self.done, self.t0 = total, 0, time.monotonic()
        self.label = ''
        self.tty = sys.stderr.isatty()
        self._last = 0.0

    def step(self, label: str) -> None:
        self.done += 1
        self.label = label
        if not self.tty:        # a log: one line per step, no carriage returns
            el = time.monotonic() - self.t0
            sys.stderr.write(f'[bench {self.done}/{self.total} {el:5.0f} s] {label}\n')
        self.show()

    def show(self, extra: str = '') -> None:
        now = time.monotonic()
        if not self.tty or now - self._last < 0.5:
            return
        self._last = now
        line = f'[bench {self.done}/{self.total} {now - self.t0:5.0f} s] {self.label} {extra}'
        sys.stderr.write('\r' + line[:100].ljust(100))
        sys.stderr.flush()

    def wait(self, seconds: float, poll=None) -> None:
        """Sleep ``seconds`` showing the countdown; ``poll()`` True ends early."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            if poll is not None and poll():
                return
            self.show(f'{end - time.monotonic():4.0f} s left')
            # a poll is looked at every 50 ms: a process that ended is not waited on for
            # up to half a second (a dozen waits of a quick run)
            time.sleep(min(0.05 if poll is not None else 0.5,
                           max(0.0, end - time.monotonic())))


def _stats_ms(values_ns: Sequence[float], quantiles: Sequence[float] = (50, 99)
              ) -> Dict[str, float]:
    """Count, percentiles (keys ``p50_ms``, ``p99_ms``, ``p999_ms`` for 99.9) and max, ms."""
    import numpy as np
    keys = [f"p{f'{q:g}'.replace('.', '')}_ms" for q in quantiles]
    if not len(values_ns):
        return {'n': 0, **dict.fromkeys(keys), 'max_ms': None}
    v = np.asarray(values_ns, dtype=float) * 1e-6
    return {'n': int(v.size),
            **{k: round(float(np.percentile(v, q)), 3) for k, q in zip(keys, quantiles)},
            'max_ms': round(float(v.max()), 3)}


def _stat(path: str) -> Tuple[str, List[str]]:
    """
    Read a ``/proc/.../stat`` file: (the name, the fields after it).

    The fields are counted from the state (``fields[1]`` the parent's pid, ``[11]`` and
    ``[12]`` utime and stime in clock ticks). Raises OSError when the task is gone.
    """
    with open(path) as f:
        head, tail = f.read().rsplit(')', 1)
    return head.split('(', 1)[1], tail.split()


def cpu_ticks(pid: int, tid: Optional[int] = None) -> Optional[int]:
    """Return utime + stime (clock ticks) of process ``pid`` or its thread ``tid``; None: gone."""
    path = f'/proc/{pid}/stat' if tid is None else f'/proc/{pid}/task/{tid}/stat'
    try:
        fields = _stat(path)[1]
        return int(fields[11]) + int(fields[12])
    except (OSError, IndexError, ValueError):
        return None


def thread_stats(pid: int) -> Dict[int, tuple]:
    """
    Return {tid: (name, user, system ticks, voluntary switches, ready wait ns, runs)}.

    One entry per thread of ``pid``, from ``/proc/PID/task/TID/{stat,status,schedstat}``
    (the last two 0 where the kernel keeps no schedstat); a thread that ends meanwhile is
    left out. ``tools/thread_cpu.py`` and the bare floor's threads read it.
    """
    out = {}
    base = f'/proc/{pid}/task'
    for tid in os.listdir(base):
        try:
            name, fields = _stat(f'{base}/{tid}/stat')
            switches = 0
            with open(f'{base}/{tid}/status') as f:
                for line in f:
                    if line.startswith('voluntary_ctxt_switches:'):
                        switches = int(line.split()[1])
            wait_ns = runs = 0
            try:
                with open(f'{base}/{tid}/schedstat') as f:
                    _, wait_ns, runs = (int(v) for v in f.read().split()[:3])
            except (OSError, ValueError):
                pass
            out[int(tid)] = (name, int(fields[11]), int(fields[12]), switches, wait_ns, runs)
        except (OSError, IndexError, ValueError):
            continue
    return out


def _descendants(pid: int) -> List[int]:
    """``pid`` and every process below it (from /proc)."""
    parent: Dict[int, int] = {}
    for d in os.listdir('/proc'):
        if d.isdigit():
            try:
                parent[int(d)] = int(_stat(f'/proc/{d}/stat')[1][1])
            except (OSError, IndexError, ValueError):
                pass
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += [c for c, pp in parent.items() if pp == p]
    return out


def _proc_name(pid: int) -> str:
    try:
        with open(f'/proc/{pid}/cmdline', 'rb') as f:
            args = f.read().decode(errors='replace').split('\0')
    except OSError:
        return '?'
    if pid == os.getpid():
        return 'bench (source, sink)'
    for i, a in enumerate(args):
        if a.startswith('trampoline_quadruped.nodes.'):
            return a.rsplit('.', 1)[1]
        if a == 'trampoline_quadruped.cli.main':
            return 'trampoline run'
        if a == 'trampoline_quadruped.cli.bench_nodes':
            return 'relay ' + ' '.join(args[i + 1:i + 3]).strip()
        if a.startswith('trampoline_quadruped.'):
            return a.rsplit('.', 1)[1]
    return 'trampoline run' if 'run' in args else os.path.basename(args[0] or '?')


class CpuSampler:
    """CPU % of one core per process of a tree, between :meth:`start` and :meth:`stop`."""

    def __init__(self, pid: int, exclude: Sequence[int] = ()):
        self.pid = pid
        self.exclude = set(exclude)          # these and their descendants (the probe)
        self.a: Dict[int, int] = {}
        self.t_a = 0.0

    def start(self) -> None:
        skip = {d for p in self.exclude for d in _descendants(p)}   # each p among them
        self.a = {p: t for p in _descendants(self.pid)
                  if p not in skip and (t := cpu_ticks(p)) is not None}
        self.t_a = time.monotonic()

    def stop(self) -> Dict[str, float]:
        hz = os.sysconf('SC_CLK_TCK')
        dt = time.monotonic() - self.t_a
        out: Dict[str, float] = {}
        for p in _descendants(self.pid):
            b = cpu_ticks(p)
            if b is None or p not in self.a:
                continue
            pct = 100.0 * (b - self.a[p]) / hz / dt
            name = _proc_name(p)
            nodes = ('gait', 'balance', 'motion', 'foot', 'imu', 'servo', 'sim', 'mcap')
            if pct > 0.05 or name.startswith(nodes):
                out[name] = round(out.get(name, 0.0) + pct, 1)
        return out


def _env(domain: Optional[int] = None) -> Dict[str, str]:
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if domain is not None:
        env['ROS_DOMAIN_ID'] = str(domain)
    return env


def _stop(procs: Sequence[subprocess.Popen], timeout_s: float = 10.0) -> None:
    for sig, wait in ((signal.SIGINT, timeout_s), (signal.SIGKILL, 3.0)):
        alive = [p for p in procs if p.poll() is None]
        for p in alive:
            try:
                os.killpg(p.pid, sig)
            except (ProcessLookupError, PermissionError):
                pass
        end = time.monotonic() + wait
        for p in alive:
            try:
                p.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass


def _spawn(cmd: List[str], log: Path, env=None) -> subprocess.Popen:
    with open(log, 'wb') as f:
        return subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT, env=env or _env(),
                                start_new_session=True, cwd=ROOT)


def _config(name: str) -> str:
    return str(ROOT / 'config' / name)


# -- a, b: graph latency -------------------------------------------------------------------
def _latency(kind: str, layout: str, seconds: float, tmp: Path, progress: Progress) -> dict:
    """Source stamp -> sink latency of the baseline or the controller graph."""
    import rclpy
    from rclpy.parameter import Parameter

    from . import bench_nodes as bn
    from ..ros.monitor import RunMonitor
    from ..ros.spin import freeze_startup_objects, make_executor, Spinner

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    procs: List[subprocess.Popen] = []
    probe: Optional[subprocess.Popen] = None
    nodes = []
    executor = None
    try:
        if kind == 'baseline':
            source = bn.Source(bn.B_IMU, bn.B_CONTACTS, context=ctx)
            sink = bn.Sink(bn.B_OUT, context=ctx)
        else:
            source = bn.Source(context=ctx)
            sink = bn.Sink(context=ctx)
        monitor = RunMonitor(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=False)])
        params = ['--ros-args', '--params-file', _config('hopping.yaml')]
        if layout == 'one':
            if kind == 'baseline':
                nodes = bn.baseline_nodes(ctx)
            else:
                import importlib

                from .run import CLASSES
                for name in CONTROLLER:
                    cls = getattr(importlib.import_module(f'trampoline_quadruped.nodes.{name}'),
                                  CLASSES[name])
                    nodes.append(cls(context=ctx, cli_args=params))
        else:
            if kind == 'baseline':
                cmds = [[sys.executable, '-m', 'trampoline_quadruped.cli.bench_nodes',
                         'relay', n] for n in bn.RELAYS]
                cmds.append([sys.executable, '-m', 'trampoline_quadruped.cli.bench_nodes',
                             'mux'])
            else:
                cmds = [[sys.executable, '-m', f'trampoline_quadruped.nodes.{n}'] + params
                        for n in CONTROLLER]
            procs = [_spawn(c, tmp / f'{kind}-{i}.log') for i, c in enumerate(cmds)]
        executor = make_executor(ctx)
        for n in [source, sink, monitor] + nodes:
            executor.add_node(n)
        spinner = Spinner(executor, sink)
        freeze_startup_objects()
        # the probe on each CPU from here (it starts while the graph connects and settles:
        # the source must not stop, or a mux of its own process would latch), to tell an
        # outlier of the window that the machine made
        probe_json = tmp / f'sched-{kind}-{layout}.json'
        probe = _spawn_probe(seconds + 90.0, SCHED_PERIOD_MS[1], probe_json,
                             tmp / f'sched-{kind}-{layout}.log')
        sink.active = True
        end = time.monotonic() + 30.0
        while len(sink.latency_ns) < CONNECTED_SAMPLES and time.monotonic() < end:
            spinner.spin()
            progress.show('connecting')
        # the mux arms its stale check at 0.5 s; node processes go on discovering each
        # other's endpoints for a few seconds after the first samples get through, and in
        # that time a publish of the source could block for 335 ms (docs/PERFORMANCE.md)
        settle = time.monotonic() + (1.0 if layout == 'one' else SETTLE_SEPARATE_S)
        while time.monotonic() < settle:
            spinner.spin()
        mux = next((n for n in nodes if n.get_name() == 'foot_mux'), None)

        def late() -> Optional[int]:
            if mux is not None:
                return int(mux.assembler.counters['late_ticks'])
            v = monitor.diag_value('foot_mux', 'assembler_late_ticks')
            return None if v is None else int(float(v))

        def latched() -> Optional[bool]:
            if mux is not None:
                return bool(mux.core.latched)
            v = monitor.diag_value('foot_mux', 'latched')
            return None if v is None else v == 'True'

        late0 = late()
        sink.latency_ns.clear()
        source.sent.clear()
        wall_minus_mono = time.time_ns() - time.monotonic_ns()
        source.active = True
        cpu = CpuSampler(os.getpid(), exclude=[probe.pid])
        cpu.start()
        c0 = time.process_time()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            spinner.spin()
            progress.show(f'{end - time.monotonic():4.0f} s left')
        source.active = False
        cpu_self = 100.0 * (time.process_time() - c0) / seconds
        cpu_procs = cpu.stop()
        # the last samples on their way (until every sent one came, at most 1.5 s: one held
        # up at the window's end is its worst); a mux in its own process reports its late
        # ticks on /diagnostics (1 Hz), so wait for its next status
        t_end = time.monotonic()
        need = 1.5 if procs and kind == 'controller' else 0.3
        sent = list(source.sent)
        while time.monotonic() < t_end + 1.5:
            spinner.spin()
            if time.monotonic() >= t_end + need and all(
                    s in sink.latency_ns for s in sent[-50:]):
                break
        late1 = late()
        _stop([probe])
        machine = json.loads(probe_json.read_text()) if probe_json.exists() else None
        lat = [sink.latency_ns[s] for s in source.sent if s in sink.latency_ns]
        out = {'layout': layout, 'seconds': seconds, 'sent': len(source.sent),
               'received': len(lat), **_stats_ms(lat),
               'bench_process_cpu_pct': round(cpu_self, 1)}
        out.update(outlier(source.sent, sink.latency_ns, machine, wall_minus_mono))
        if machine:
            out['machine'] = _probe_summary(machine, keep_gaps=5)
        if procs:
            out['node_processes_cpu_pct'] = cpu_procs
        if kind == 'controller':
            out['late_ticks'] = (late1 - late0) if None not in (late0, late1) else None
            # a latched mux answers each IMU sample at once with the safe stance: the
            # figures would be of a graph without its generators
            out['mux_latched'] = latched()
            if out['mux_latched']:
                return {'layout': layout, 'seconds': seconds, 'mux_latched': True,
                        'error': 'foot_mux latched the safe stance during the run: the '
                                 "latency is not the controller graph's",
                        'figures_while_latched': out}
        return out
    finally:
        _stop(procs + ([probe] if probe is not None else []))
        if executor is not None:
            executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)


def outlier(sent: Dict[int, int], latency_ns: Dict[int, int], machine: Optional[dict],
            wall_minus_mono_ns: int) -> dict:
    """
    Say where the worst sample of a latency run came from.

    ``sent``: the source's stamps (wall ns, in order); ``latency_ns``: stamp -> latency.
    ``max_at_s``: when the worst sample was stamped, from the first; ``source_max_gap_ms``:
    the longest time between two of the source's samples (its own process stopped: the
    samples of that time were never sent, and those queued behind it came late);
    ``source_gap_before_max_ms``: the gap just before the worst sample;
    ``machine_lost_ms_at_max``: the most the probe of one CPU was held off during the
    worst sample's journey (:func:`.bench_sched.machine_stall_near`; null without the
    probe's result or when not every CPU's probe was sampling yet).
    """
    stamps = list(sent)
    got = [(latency_ns[s], s) for s in stamps if s in latency_ns]
    if not got:
        return {}
    worst, at = max(got)
    gap = max((b - a for a, b in zip(stamps, stamps[1:])), default=0)
    i = stamps.index(at)
    out = {'max_at_s': round((at - stamps[0]) * 1e-9, 3),
           'source_max_gap_ms': round(gap * 1e-6, 2),
           'source_gap_before_max_ms': round((at - stamps[i - 1]) * 1e-6, 2) if i else None,
           'machine_lost_ms_at_max': None}
    if machine is not None and machine.get('sampling_from_ns') is not None \
            and machine['sampling_from_ns'] <= at - wall_minus_mono_ns:
        arrival_mono = at + worst - wall_minus_mono_ns
        out['machine_lost_ms_at_max'] = machine_stall_near(machine, arrival_mono,
                                                           max(worst * 1e-6, 1.0))
    return out


# -- c: hardware path ----------------------------------------------------------------------
def _hardware(layout: str, seconds: float, tmp: Path, progress: Progress,
              bare_s: float = 0.0) -> dict:
    """Measure the hardware path in ``layout``; with ``bare_s`` (one process) its floor too."""
    ports = tmp / f'ports-{layout}.yaml'
    sim_stats = tmp / f'sims-{layout}.json'
    sims = _spawn([sys.executable, '-m', 'trampoline_quadruped.hw.simulators',
                   '--ports-yaml', str(ports), '--stats-json', str(sim_stats)],
                  tmp / f'sims-{layout}.log')
    probe_json = tmp / f'sched-{layout}.json'
    # ended with the run (SIGINT); the bound only keeps a hung bench from growing its list
    probe = _spawn_probe(seconds + 180.0, SCHED_PERIOD_MS[1], probe_json,
                         tmp / f'sched-{layout}.log')
    procs = [sims, probe]
    try:
        out = _hardware_run(layout, seconds, tmp, progress, ports, sims, procs)
        _stop([probe])                    # before the bare floor: the run's window only
        if layout == 'one' and bare_s and 'error' not in out:
            out['bare'] = _hardware_bare(bare_s, tmp, progress, ports)
    finally:
        _stop(procs)
    if 'error' not in out:
        stats = json.loads(sim_stats.read_text()) if sim_stats.exists() else None
        machine = json.loads(probe_json.read_text()) if probe_json.exists() else None
        out.update(latch_cause(out, stats, machine))
        lates = out.pop('late_tick_mono_ns', None)
        if lates is not None and machine:
            # the late ticks of the measured window that a stall of the machine explains
            # (one process: the run lists when each happened)
            out['late_ticks_after_machine_stall'] = after_stall(machine, lates)
        if machine:
            out['machine'] = _probe_summary(machine)
        if stats:
            # how starved the simulated devices were: their own longest silences
            out['simulators_max_gap_ms'] = {k: v['max_tick_gap_ms'] for k, v in stats.items()}
            out['simulators_gaps_over_20ms'] = {k: len(v['gaps']) for k, v in stats.items()}
    return out


def _spawn_probe(seconds: float, period_ms: float, out: Path, log: Path) -> subprocess.Popen:
    """Start the scheduling-latency probe (SIGINT ends it and it writes ``out``)."""
    return _spawn([sys.executable, '-m', 'trampoline_quadruped.cli.bench_sched',
                   '--seconds', str(seconds), '--period-ms', str(period_ms),
                   '--priority', str(SCHED_PRIORITY), '--json', str(out)], log)


def _probe_summary(result: dict, keep_gaps: int = 20) -> dict:
    """Return the probe's figures with only its ``keep_gaps`` worst wake-ups listed."""
    out = {k: v for k, v in result.items() if k != 'gaps'}
    gaps = sorted(result.get('gaps', []), key=lambda g: -g[1])[:keep_gaps]
    out['worst_gaps'] = sorted(gaps)
    return out


def _machine_sched(seconds: float, tmp: Path, progress: Progress) -> dict:
    """Measure the machine's own scheduling latency, nothing else of the bench running."""
    out = tmp / 'sched-idle.json'
    probe = _spawn_probe(seconds, SCHED_PERIOD_MS[0], out, tmp / 'sched-idle.log')
    try:
        progress.wait(seconds + 20.0, poll=lambda: probe.poll() is not None)
    finally:
        _stop([probe])
    if not out.exists():
        return {'error': f'the probe wrote nothing (exit {probe.returncode}); '
                         f'log {tmp / "sched-idle.log"}'}
    return _probe_summary(json.loads(out.read_text()))


def _hardware_bare(seconds: float, tmp: Path, progress: Progress, ports: Path) -> dict:
    """Measure the one-process hardware path's bare floor on the same simulated devices."""
    out = tmp / 'hw-bare.json'
    warm = 1.0 if seconds < 10 else 2.0
    bare = _spawn([sys.executable, '-m', 'trampoline_quadruped.cli.bench_hw_bare',
                   '--ports-yaml', str(ports), '--seconds', str(seconds), '--warm', str(warm),
                   '--json', str(out)], tmp / 'hw-bare.log')
    try:
        progress.wait(seconds + warm + 30.0, poll=lambda: bare.poll() is not None)
    finally:
        _stop([bare])
    if not out.exists():
        return {'error': f'the bare floor wrote nothing (exit {bare.returncode}); '
                         f'log {tmp / "hw-bare.log"}'}
    return json.loads(out.read_text())


#: the devices whose silence each kind of stale-input latch follows from
_STALE_DEVICE = (('imu stale', 'imu'), ('/foot_contacts stale', 'feet'))


def _stale_age_ms(reason: str) -> Optional[float]:
    """Return the age in a stale-input reason ("gait stale (33 ms > 30 ms)" -> 33.0), or None."""
    if ' stale (' not in reason:
        return None
    try:
        return float(reason.split(' stale (', 1)[1].split(' ms', 1)[0])
    except (IndexError, ValueError):
        return None


def _torque_timeout_ms() -> float:
    """Return the servo driver's ``command_timeout`` (ms) in the hardware runs' params."""
    from ..core.params import load_params
    files = [_config('hardware.yaml'), _config('hopping.yaml')]
    return 1e3 * float(load_params(files, 'servo_bus_driver')['command_timeout'])


def latch_cause(result: dict, sim_stats: Optional[dict],
                machine: Optional[dict] = None) -> dict:
    """
    Tell a latch the machine or the device simulators caused from one the graph caused.

    A stale-input latch ("imu stale (39 ms > 30 ms)") at monotonic time L says nothing
    reached the mux for that long. When the scheduling-latency probe (``machine``, a
    SCHED_FIFO process pinned to each CPU beside the run: :mod:`.bench_sched`) was itself
    held off one CPU for at least half that age just before L, nothing on that CPU could
    run: the machine's. Else,
    when the simulated device itself sent nothing for at least half that time, ending in
    the last 50 ms before L (its own tick gap: its Python thread waited for a core or the
    GIL), the stall was the simulator's: a real IMU or foot-switch board streams on its own
    clock. Anything else (another reason, no matching gap, no timing) is the graph's.
    """
    reason = result.get('latch_reason') or ''
    since = result.get('latch_mono_ns')
    if not result.get('latches'):
        return {'latch_cause': None, 'latches_graph': 0}
    age = _stale_age_ms(reason)
    if not since and result.get('torque_latch_mono_ns'):
        # the servo driver's latch alone: no command for its timeout before it
        since = result['torque_latch_mono_ns']
        if 'command timeout' in reason:
            age = _torque_timeout_ms()
    found = None
    near = {}   # the simulators' gaps within 1 s of the latch: (end - latch ms, gap ms)
    if since and sim_stats:
        near = {dev: [(round((end - since) * 1e-6, 1), gap) for end, gap in st.get('gaps', [])
                      if abs(end - since) < 1e9] for dev, st in sim_stats.items()}
    if since and age is not None and machine:
        lost = machine_stall_near(machine, since, age)
        if lost >= 0.5 * age:
            return {'latch_cause': f'machine: a SCHED_FIFO probe was held off a CPU for '
                                   f'{lost:.0f} ms of the {age:.0f} ms before it',
                    'latches_graph': 0, 'machine_lost_ms_near_latch': lost,
                    'simulator_gaps_near_latch': near}
    for prefix, dev in _STALE_DEVICE:
        if not reason.startswith(prefix) or not since or not sim_stats or dev not in sim_stats \
                or age is None:
            continue
        for end_ns, gap_ms in sim_stats[dev].get('gaps', []):
            if gap_ms >= 0.5 * age and since - 50e6 <= end_ns <= since + 5e6:
                found = (dev, gap_ms)
    if found:
        return {'latch_cause': f'simulator: the simulated {found[0]} sent nothing for '
                               f'{found[1]:.0f} ms just before it', 'latches_graph': 0,
                'simulator_gaps_near_latch': near}
    return {'latch_cause': 'graph' if since else 'graph (no latch time reported)',
            'latches_graph': int(result['latches']), 'simulator_gaps_near_latch': near}


def _hardware_run(layout: str, seconds: float, tmp: Path, progress: Progress, ports: Path,
                  sims: subprocess.Popen, procs: list) -> dict:
    progress.wait(20.0, poll=ports.exists)
    if not ports.exists():
        return {'error': 'the device simulators did not start'}
    time.sleep(0.5)
    summary = tmp / f'hw-{layout}.json'
    # the graph's start-up; nine processes take the full 6 s (--quick: 6 s runs)
    warm = 4.5 if seconds < 10 and layout == 'one' else 6.0
    cmd = [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run', '--mode',
           'hardware', '--params', _config('hardware.yaml'), '--params', str(ports),
           '--params', _config('hopping.yaml'), '--duration', str(seconds + warm),
           '--settle', str(HARDWARE_SETTLE_S), '--quiet', '--summary-json', str(summary)]
    if layout == 'separate':
        cmd.append('--separate-processes')
    launched_ns = time.monotonic_ns()
    graph = _spawn(cmd, tmp / f'hw-{layout}.log')
    procs.insert(0, graph)
    progress.wait(warm)
    cpu, cpu_sims = CpuSampler(graph.pid), CpuSampler(sims.pid)
    cpu.start()
    cpu_sims.start()
    progress.wait(seconds - 1.0, poll=lambda: graph.poll() is not None)
    per_proc = cpu.stop()
    sims_cpu = sum(cpu_sims.stop().values())
    try:
        graph.wait(seconds + 60.0)
    except subprocess.TimeoutExpired:
        return {'error': 'trampoline run --mode hardware did not finish'}
    if not summary.exists():
        return {'error': f'no summary (exit {graph.returncode}); log {tmp}'}
    s = json.loads(summary.read_text())
    ticks_all = int(s.get('samples') or 0)
    late_all = int(s.get('late_ticks') or 0)
    # the target's figure: the measured window after the start-up (as the CPU), where the
    # run knows it; else the whole run
    steady = s.get('late_ticks_steady')
    ticks = int(s.get('samples_steady') or 0) if steady is not None else ticks_all
    late = int(steady) if steady is not None else late_all
    observer = per_proc.pop('trampoline run', 0.0) if layout == 'separate' else 0.0
    return {'layout': layout, 'seconds': seconds, 'ticks': ticks, 'late_ticks': late,
            'late_pct': round(100.0 * late / ticks, 3) if ticks else None,
            'ticks_all': ticks_all, 'late_ticks_all': late_all,
            'late_pct_all': round(100.0 * late_all / ticks_all, 3) if ticks_all else None,
            'late_tick_mono_ns': s.get('late_tick_mono_ns'),
            # whether the safety stack latched: the mux's safe stance or the servo driver's
            # torque off (either stops the robot; one stall can cause both); the cause
            # below is the mux's
            'latches': int(bool(s.get('safe_stance')) or bool(s.get('torque_latches'))),
            'torque_latches': s.get('torque_latches'), 'torque_reason': s.get('torque_reason'),
            'latch_reason': s.get('safe_reason') or (
                f"torque off: {s.get('torque_reason')}" if s.get('torque_latches') else ''),
            'latch_mono_ns': s.get('safe_since_mono_ns'),
            # the servo driver's first latch, on the same clock (None without one)
            'torque_latch_mono_ns': s.get('torque_latch_mono_ns'),
            # the first latch, seconds from the graph's launch: one before `warm_s` came
            # while the graph was starting (before the measured window), one after it in
            # the window
            'latch_at_s': _latch_at_s(launched_ns, s.get('safe_since_mono_ns')
                                      if s.get('safe_stance') else None,
                                      s.get('torque_latch_mono_ns')),
            'warm_s': warm,
            'mux_stalls': s.get('mux_stalls'), 'mux_stale_averted': s.get('mux_stale_averted'),
            'cpu_pct': per_proc, 'cpu_graph_pct': round(sum(per_proc.values()), 1),
            'cpu_observer_pct': round(observer, 1), 'cpu_simulators_pct': round(sims_cpu, 1)}


def _latch_at_s(launched_ns: int, *latch_ns) -> Optional[float]:
    """Seconds from ``launched_ns`` to the first of the latch times given (None: none)."""
    times = [int(t) for t in latch_ns if t]
    return round((min(times) - launched_ns) * 1e-9, 2) if times else None


# -- d: the twin ---------------------------------------------------------------------------
def _teleop() -> subprocess.Popen:
    """teleop_keyboard in a pty of its own (it needs a terminal), publishing zero Twists."""
    master, slave = pty.openpty()

    def _own_terminal():
        os.setsid()
        fcntl.ioctl(0, termios.TIOCSCTTY, 0)

    exe = os.path.join(os.path.dirname(sys.executable), 'teleop_keyboard')
    cmd = [sys.executable, '-m', 'trampoline_quadruped.nodes.teleop_keyboard']
    if os.path.exists(exe):
        cmd = [exe]
    p = subprocess.Popen(cmd, stdin=slave, stdout=slave, stderr=slave, close_fds=True,
                         preexec_fn=_own_terminal, env=_env(), cwd=ROOT)
    os.close(slave)
    os.set_blocking(master, False)
    p._pty_master = master  # noqa: SLF001 - kept open while it runs, closed in _twin
    return p


def _sim_run(name: str, seconds: float, tmp: Path, progress: Progress, extra=()) -> dict:
    summary = tmp / f'{name}.json'
    cmd = [sys.executable, '-m', 'trampoline_quadruped.cli.main', 'run', '--mode', 'sim',
           '--params', _config('hopping.yaml'), '--duration', str(seconds), '--quiet',
           '--summary-json', str(summary), *extra]
    p = _spawn(cmd, tmp / f'{name}.log')
    try:
        progress.wait(seconds * 3 + 60.0, poll=lambda: p.poll() is not None)
    finally:
        _stop([p])
    if not summary.exists():
        return {'error': f'no summary (exit {p.returncode}); log {tmp / (name + ".log")}'}
    s = json.loads(summary.read_text())
    ticks = int(s.get('sim_ticks') or s.get('samples') or 0)
    missed = s.get('missed_ticks')
    return {'seconds': seconds, 'rtf': s.get('rtf'), 'ticks': ticks, 'missed_ticks': missed,
            'late_steps': s.get('late_steps'),
            'missed_pct': (round(100.0 * missed / ticks, 3) if ticks and missed is not None
                           else None),
            'late_mux_ticks': s.get('late_ticks'), 'stance_s': s.get('stance_s'),
            'flight_s': s.get('flight_s'), 'two_leg_landings': s.get('two_leg_landings'),
            'tipped': s.get('tipped'), 'wall_s': s.get('wall_s'),
            'bag_missing_ticks': s.get('bag_missing_ticks')}


def _twin(quick: bool, tmp: Path, progress: Progress) -> dict:
    q = 0 if quick else 1
    out: Dict[str, object] = {}
    lock = SECONDS['lockstep'][q]
    progress.step('twin: lockstep, one process')
    out['lockstep_one'] = _sim_run('lockstep-one', lock, tmp, progress)
    progress.step('twin: lockstep, one process, recorder')
    out['lockstep_recorder'] = _sim_run('lockstep-rec', lock, tmp, progress,
                                        ('--record', str(tmp / 'lockstep.mcap')))
    progress.step('twin: lockstep, separate processes')
    out['lockstep_separate'] = _sim_run('lockstep-sep', lock, tmp, progress,
                                        ('--separate-processes',))
    progress.step('twin: realtime, recorder and teleop_keyboard')
    teleop = _teleop()
    try:
        out['realtime'] = _sim_run('realtime', SECONDS['realtime'][q], tmp, progress,
                                   ('--realtime', '--record', str(tmp / 'realtime.mcap')))
    finally:
        _stop([teleop])
        os.close(teleop._pty_master)  # noqa: SLF001
    progress.step('twin: closed loop without ROS, physics alone, the bare lockstep loop')
    out['closed_loop'] = _closed_loop(SECONDS['closed_loop'][q])
    out['physics'] = _physics(SECONDS['physics'][q])
    from .bench_nodes import lockstep_bare
    out['lockstep_bare'] = lockstep_bare(SECONDS['physics'][q])
    return out


def _closed_loop(seconds: float) -> dict:
    from ..sim import closed_loop
    rec = closed_loop.run(seconds, closed_loop.controller_params([_config('hopping.yaml')]))
    return {'seconds': seconds, 'rtf': round(rec.rtf, 2),
            'flight_s': rec.metrics.get('flight_s'), 'stance_s': rec.metrics.get('stance_s')}


def _physics(seconds: float) -> dict:
    """Step pybullet with a fixed command (the standing robot): the upper bound."""
    from ..core.robot import load_robot_config
    from ..sim.config import load_sim_config
    from ..sim.world import World
    robot, cfg = load_robot_config(), load_sim_config()
    world = World(robot, cfg, seed=0)
    try:
        world.command(robot.nominal_stance)
        world.step_ticks(int(0.5 / cfg.control_dt))
        n = int(round(seconds / cfg.control_dt))
        t0 = time.perf_counter()
        world.step_ticks(n)
        wall = time.perf_counter() - t0
    finally:
        world.close()
    return {'seconds': seconds, 'rtf': round(n * cfg.control_dt / wall, 2),
            'ms_per_tick': round(wall / n * 1e3, 3)}


# -- e: recorder ---------------------------------------------------------------------------
#: quiet time after each rate's window: the recorder catches up before the next rate
RECORDER_GAP_S = 0.5


def _recorder(seconds: float, tmp: Path, progress: Progress) -> dict:
    """
    Highest per-topic rate on every contract topic that the recorder keeps whole.

    One recorder process takes every rate in turn (one start-up, one matching, one
    warm-up); each rate is a window of publish times, counted apart in the one bag.
    """
    import rclpy
    from rclpy.qos import QoSProfile

    from ..ros import qos as contract

    bag = tmp / 'rec.mcap'
    log = tmp / 'rec.log'
    rec = _spawn([sys.executable, '-m', 'trampoline_quadruped.nodes.mcap_recorder',
                  '--ros-args', '-p', f'output:={bag}', '-p', 'max_duration:=0.0'], log)
    windows = []                            # (rate, start_ns, end_ns, per topic, msg/s)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('bench_recorder_source', context=ctx)
    try:
        pubs = []
        for topic, (typ, prof) in contract.CONTRACT.items():
            try:
                cls = _msg_class(typ)
            except ImportError:
                continue                    # tf2_msgs is not on PyPI
            qos = QoSProfile(depth=5000, reliability=prof.reliability,
                             durability=prof.durability)
            pubs.append((node.create_publisher(cls, topic, qos), _sample(cls)))
        # the topics published here only: without tf2_msgs (the PyPI wheels) nothing
        # subscribes /tf, and waiting for it cost 30 s a rate
        names = [p.topic_name for p, _ in pubs]
        end = time.monotonic() + 30.0
        while time.monotonic() < end and rec.poll() is None and not all(
                node.count_subscribers(t) > 0 for t in names):
            progress.show('recorder: waiting for it to subscribe')
            time.sleep(0.1)
        if rec.poll() is not None or not all(node.count_subscribers(t) > 0 for t in names):
            return {'seconds': seconds, 'runs': [], 'max_lossless_msgs_per_s': None,
                    'error': (f'mcap_recorder exited (code {rec.returncode})'
                              if rec.poll() is not None else
                              'mcap_recorder did not subscribe every topic in 30 s')
                    + f'; log {log}'}
        # a warm-up of 1 s at 20 Hz a topic, not counted: the recorder's side of the
        # matching can lag the side seen here (a fixed 1 s wait before the window lost
        # the window's first 0.5 s of some topics at the first rate on a slow machine),
        # and the first send to its port opens it (a 333 ms health check at times)
        for _ in range(20):
            for pub, msg in pubs:
                pub.publish(msg)
            time.sleep(0.05)
        time.sleep(0.2)
        for rate in RECORDER_RATES_HZ:
            n = int(seconds * rate)
            period = 1.0 / rate
            start_ns = time.time_ns()
            t0 = time.monotonic()
            for k in range(n):
                for pub, msg in pubs:
                    pub.publish(msg)
                delay = t0 + (k + 1) * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                if k % int(rate) == 0:
                    progress.show(f'recorder: {rate * len(pubs):.0f} msg/s')
            achieved = n * len(pubs) / (time.monotonic() - t0)
            windows.append((rate, start_ns, time.time_ns(), n, achieved))
            time.sleep(RECORDER_GAP_S)
        time.sleep(1.0)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
        _stop([rec], timeout_s=20.0)
    counts, last_log = logged_in_windows(bag, names, [(w[1], w[2]) for w in windows])
    dropped = _recorder_dropped(log)
    results = []
    best = None
    for (rate, _s, end_ns, n, achieved), logged, last in zip(windows, counts, last_log):
        # per topic, capped at what was published here (the recorder's own /diagnostics
        # share that topic)
        got = {t: min(n, logged[t]) for t in names}
        recorded = sum(got.values())
        published = n * len(names)
        row = {'rate_hz_per_topic': rate, 'topics': len(names),
               'msgs_per_s': round(achieved, 0), 'published': published,
               'recorded': recorded, 'lost': published - recorded,
               'lost_by_topic': {t: n - c for t, c in got.items() if c < n},
               # what the recorder's writer dropped of this window: none where every
               # message was recorded; where some were lost, unknown here (the process's
               # count, of every rate, is the section's `recorder_dropped`)
               'recorder_dropped': 0 if published == recorded else None,
               # how long after the window's end the recorder took its last message (log
               # time): over RECORDER_GAP_S the next rate began on a backlog of this one
               'recorder_lag_s': (round((last - end_ns) * 1e-9, 3) if last is not None
                                  else None)}
        results.append(row)
        if row['lost'] > 0:
            break                           # the rates after it ran on its backlog
        best = row['msgs_per_s']
    # the writer's drops (a full queue, a write error) over the whole process, every rate:
    # its last log line. A loss beyond it was never delivered to the recorder
    return {'seconds': seconds, 'runs': results, 'max_lossless_msgs_per_s': best,
            'recorder_dropped': dropped}


def logged_in_windows(bag: Path, topics: Sequence[str], windows: Sequence[Tuple[int, int]]
                      ) -> Tuple[List[Dict[str, int]], List[Optional[int]]]:
    """
    Count the messages of ``topics`` in ``bag`` published in each window [start, end] ns.

    The times are wall-clock, as the publish time a recorder logs (the middleware's source
    timestamp; the log time, when it received the message, where that is 0). Returns one
    count per topic for each window, and each window's latest log time (None: nothing).
    """
    from ..recording.reader import iter_messages

    counts = [dict.fromkeys(topics, 0) for _ in windows]
    last: List[Optional[int]] = [None] * len(windows)
    try:
        for _schema, channel, message in iter_messages(bag, topics=topics):
            # the publisher's own stamp (this host's wall clock; the log time where the
            # middleware gave none): a transient-local or repaired warm-up sample that
            # reached the recorder in a window is not the window's
            sent = message.publish_time or message.log_time
            for i, ((start, end), c) in enumerate(zip(windows, counts)):
                if start <= sent <= end and channel.topic in c:
                    c[channel.topic] += 1
                    last[i] = max(last[i] or 0, message.log_time)
                    break
    except FileNotFoundError:
        pass                                # no bag: nothing was recorded
    return counts, last


def _recorder_dropped(log: Path):
    """Return the writer's dropped count from the recorder's last log line (None if absent)."""
    import re
    try:
        found = re.findall(r'messages written, (\d+) dropped', log.read_text(errors='replace'))
    except OSError:
        return None
    return int(found[-1]) if found else None


def _msg_class(typ: str):
    import importlib
    pkg, _, name = typ.split('/')
    return getattr(importlib.import_module(f'{pkg}.msg'), name)


def _sample(cls):
    msg = cls()
    if hasattr(msg, 'header'):
        msg.header.stamp.sec = 1
    if cls.__name__ == 'JointState':
        msg.name = ['LF', 'RF', 'LH', 'RH']
        msg.position = [1.0, 0.0, 1.0, 0.0]
    return msg


# -- the command ---------------------------------------------------------------------------
#: /proc/cpuinfo fields kept beside the model name: VMs name different CPU generations
#: alike ("AMD EPYC"), and physics alone ran 5.6x on one such VM and 12x on another
CPUINFO_KEYS = {'cpu family': 'cpu_family', 'model': 'cpu_model_id', 'stepping': 'cpu_stepping',
                'bogomips': 'bogomips'}    # x86's names; ARM has BogoMIPS (keys lower-cased)


def _machine() -> dict:
    model = platform.processor() or ''
    extra = {}
    try:
        started = False
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            key, _, value = (part.strip() for part in line.partition(':'))
            key = key.lower()
            if not key:
                if started:
                    break                           # the first processor's block only
                continue
            started = True
            if key == 'model name':
                model = value
            elif key in CPUINFO_KEYS:
                extra[CPUINFO_KEYS[key]] = value
    except OSError:
        pass
    return {'cpu_model': model, **extra, 'cores': os.cpu_count(),
            'python': platform.python_version(), 'platform': platform.platform(),
            'load_avg_1min_at_start': round(os.getloadavg()[0], 2)}


def _cpu_name(m: dict) -> str:
    """Name the CPU for a table: the model name, with its family and model when known."""
    if m.get('cpu_family') is None:
        return str(m.get('cpu_model'))
    return f"{m.get('cpu_model')} (family {m['cpu_family']} model {m.get('cpu_model_id')})"


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or d.get(k) is None:
            return None
        d = d[k]
    return d


def _targets(r: dict) -> Dict[str, dict]:
    vals = {
        'hardware_one_latches': _get(r, 'hardware', 'one', 'latches'),
        'hardware_one_late_pct': _get(r, 'hardware', 'one', 'late_pct'),
        'hardware_one_cpu_pct': _get(r, 'hardware', 'one', 'cpu_graph_pct'),
        'hardware_separate_latches': _get(r, 'hardware', 'separate', 'latches'),
        'hardware_separate_late_pct': _get(r, 'hardware', 'separate', 'late_pct'),
        'hardware_separate_cpu_pct': _get(r, 'hardware', 'separate', 'cpu_graph_pct'),
        'realtime_rtf': _get(r, 'twin', 'realtime', 'rtf'),
        'realtime_missed_pct': _get(r, 'twin', 'realtime', 'missed_pct'),
        'realtime_two_leg_landings': _get(r, 'twin', 'realtime', 'two_leg_landings'),
        'lockstep_one_rtf': _get(r, 'twin', 'lockstep_one', 'rtf'),
        'lockstep_recorder_rtf': _get(r, 'twin', 'lockstep_recorder', 'rtf'),
        'lockstep_separate_rtf': _get(r, 'twin', 'lockstep_separate', 'rtf'),
        'closed_loop_rtf': _get(r, 'twin', 'closed_loop', 'rtf'),
    }
    f_rt = _get(r, 'twin', 'realtime', 'flight_s')
    f_ls = _get(r, 'twin', 'lockstep_one', 'flight_s')
    vals['realtime_flight_diff_pct'] = (round(100.0 * abs(f_rt - f_ls) / f_ls, 2)
                                        if f_rt and f_ls else None)
    c, b = _get(r, 'controller', 'one', 'p99_ms'), _get(r, 'baseline', 'one', 'p99_ms')
    vals['controller_p99_ratio_one'] = round(c / b, 2) if c and b else None
    out = {}
    for key, (label, op, target) in TARGETS.items():
        v = vals.get(key)
        met = None
        if v is not None:
            v = round(float(v), 3)
            met = {'==': v == target, '<=': v <= target, '>=': v >= target}[op]
        out[key] = {'label': label, 'value': v, 'target': f'{op} {target}', 'met': met}
    return out


def _ratios(r: dict) -> dict:
    out = {}
    for layout in ('one', 'separate'):
        c = _get(r, 'controller', layout)
        b = _get(r, 'baseline', layout)
        if c and b:
            for q in ('p50_ms', 'p99_ms', 'max_ms'):
                if c.get(q) and b.get(q):
                    out[f'controller_over_baseline_{layout}_{q[:-3]}'] = round(c[q] / b[q], 2)
    lo, ph = _get(r, 'twin', 'lockstep_one', 'rtf'), _get(r, 'twin', 'physics', 'rtf')
    cl = _get(r, 'twin', 'closed_loop', 'rtf')
    if lo and ph:
        out['lockstep_over_physics'] = round(lo / ph, 2)
    if cl and ph:
        out['closed_loop_over_physics'] = round(cl / ph, 2)
    hw = _get(r, 'hardware', 'one', 'cpu_graph_pct')
    floor = _get(r, 'hardware', 'one', 'bare', 'cpu_pct')
    if hw and floor:
        out['hardware_one_cpu_over_bare'] = round(hw / floor, 2)
    bare = _get(r, 'twin', 'lockstep_bare', 'rtf')
    if bare and ph:
        # the lockstep twin with free control maths: physics plus rclpy's bare tick
        ceiling = 1.0 / (1.0 / ph + 1.0 / bare)
        out['lockstep_ceiling_rtf'] = round(ceiling, 2)
        if lo:
            out['lockstep_over_ceiling'] = round(lo / ceiling, 2)
    return out


def _profile_name(r: dict) -> str:
    path = r.get('dds_profile')
    return Path(path).name if path else "none (Fast DDS's defaults)"


def _print(r: dict) -> None:
    print('\ntrampoline bench' + (' --quick' if r['quick'] else ''), f"({r['date']}, "
          f"{_cpu_name(r['machine'])}, {r['machine']['cores']} cores)")
    print(f'  Fast DDS profile: {_profile_name(r)}')
    for kind in ('baseline', 'controller'):
        for layout in ('one', 'separate'):
            d = _get(r, kind, layout)
            if d and 'error' in d:
                print(f'  {kind:10s} {layout:8s} {d["error"]}')
            elif d:
                extra = f", late {d['late_ticks']}" if 'late_ticks' in d else ''
                print(f'  {kind:10s} {layout:8s} latency p50 {d["p50_ms"]} / p99 {d["p99_ms"]}'
                      f' / max {d["max_ms"]} ms ({d["received"]}/{d["sent"]}){extra}')
    for key, v in r.get('ratios', {}).items():
        print(f'  {key:46s} {v}')
    d = _get(r, 'hardware', 'machine')
    if d:
        print('  machine scheduling latency ' + (d['error'] if 'error' in d else _sched_line(d)))
    for layout in ('one', 'separate'):
        d = _get(r, 'hardware', layout)
        if d and 'error' not in d:
            after = d.get('late_ticks_after_machine_stall')
            print(f'  hardware {layout:8s} late {d["late_ticks"]}/{d["ticks"]} (whole run '
                  f'{d.get("late_ticks_all")}/{d.get("ticks_all")}'
                  + (f'; {after} within 100 ms of a machine stall' if after is not None else '')
                  + f') latches {d["latches"]} '
                  + (f'at {d["latch_at_s"]} s of the run (start-up {d.get("warm_s")} s) '
                     if d.get('latch_at_s') is not None else '')
                  + f'({d.get("latch_reason") or "-"}; cause '
                  f'{d.get("latch_cause") or "-"}) graph CPU {d["cpu_graph_pct"]} % '
                  f'(simulators {d["cpu_simulators_pct"]} %, longest silence ms '
                  f'{d.get("simulators_max_gap_ms")}) {d["cpu_pct"]}')
            if d.get('machine'):
                print(f'    beside it, the machine: {_sched_line(d["machine"])}')
        elif d:
            print(f'  hardware {layout}: {d["error"]}')
    d = _get(r, 'hardware', 'one', 'bare')
    if d:
        print('  hardware bare floor ' + (d['error'] if 'error' in d else
              f"CPU {d['cpu_pct']} % {d['threads_pct']}"))
    for key in ('lockstep_one', 'lockstep_recorder', 'lockstep_separate', 'realtime',
                'closed_loop', 'physics', 'lockstep_bare'):
        d = _get(r, 'twin', key)
        if d:
            print(f'  twin {key:18s} ' + ', '.join(f'{k} {v}' for k, v in d.items()
                                                   if k in ('rtf', 'missed_ticks', 'ticks',
                                                            'flight_s', 'ms_per_tick',
                                                            'error')))
    d = _get(r, 'recorder')
    if d and 'error' in d:
        print(f'  recorder: {d["error"]}')
    elif d:
        print(f'  recorder max lossless {d["max_lossless_msgs_per_s"]} msg/s; runs '
              + '; '.join(f"{x['msgs_per_s']:.0f}/s lost {x['lost']}" for x in d['runs'])
              + f'; its writer dropped {d.get("recorder_dropped")}')
    print('  targets:')
    for key, t in r['targets'].items():
        mark = {True: 'met', False: 'NOT MET', None: 'not measured'}[t['met']]
        print(f'    {t["label"]:62s} {str(t["value"]):>8s} {t["target"]:>8s}  {mark}')


def _sched_line(d: dict) -> str:
    """One line of the scheduling-latency probe's figures."""
    if not d.get('wakeups'):
        return f"{d.get('policy')}: no wake-up recorded"
    cpus = d.get('cpus')
    where = ''
    if cpus:
        maxima = ' / '.join(str(c.get('max_ms', 'none')) for _, c in
                            sorted(cpus.items(), key=lambda kv: int(kv[0])))
        where = f'one process pinned to each of {len(cpus)} CPUs (max {maxima} ms), pooled: '
    return (f"{d.get('policy')}, {d.get('period_ms')} ms period, {where}late p50 "
            f"{d.get('p50_ms')} / p99 {d.get('p99_ms')} / max {d.get('max_ms')} ms, "
            f"{d.get('over_5ms')} wake-ups over 5 ms ({d.get('over_5ms_per_min')}/min), at most "
            f"{d.get('lost_ms_max_window')} ms lost in {d.get('window_ms'):g} ms on one CPU")


def _latch_cell(d: dict) -> str:
    if not d.get('latches'):
        return str(d.get('latches', ''))
    cause = d.get('latch_cause')
    return f"{d['latches']} ({d.get('latch_reason')}" + (f'; {cause})' if cause else ')')


def markdown(r: dict) -> str:
    """Format the figures of one run as Markdown tables (docs/PERFORMANCE.md)."""
    m = r['machine']
    out = [f"Run `{r['command']}` on {r['date'][:10]}: {_cpu_name(m)}, {m['cores']} cores, "
           f"Python {m['python']}, load average {m['load_avg_1min_at_start']} at the start; "
           f"{r.get('wall_s', 0):.0f} s. Fast DDS profile: {_profile_name(r)}.", '',
           '| graph | layout | latency p50 / p99 / max (ms) | received | late ticks |',
           '|---|---|---|---|---|']
    for kind in ('baseline', 'controller'):
        for layout in ('one', 'separate'):
            d = _get(r, kind, layout)
            if d and 'error' in d:
                out.append(f"| {kind} | {layout} | {d['error']} | | |")
            elif d:
                out.append(f"| {kind} | {layout} | {d['p50_ms']} / {d['p99_ms']} / "
                           f"{d['max_ms']} | {d['received']}/{d['sent']} | "
                           f"{d.get('late_ticks', '')} |")
    worst = []
    for kind in ('baseline', 'controller'):
        for layout in ('one', 'separate'):
            d = _get(r, kind, layout)
            if d and 'max_at_s' in d:
                lost = d.get('machine_lost_ms_at_max')
                worst.append(f"{kind} {layout} {d['max_ms']} ms at {d['max_at_s']} s (the "
                             f"source's gap before it {d.get('source_gap_before_max_ms')} ms, "
                             f"its longest {d['source_max_gap_ms']} ms; a CPU's probe held "
                             f"off {'?' if lost is None else lost} ms on its way)")
    if worst:
        out += ['', 'The worst samples: ' + '; '.join(worst) + '.']
    out += ['', '| hardware path | ticks | late | latches | CPU % of one core (graph) | '
            'simulators CPU % | per process |', '|---|---|---|---|---|---|---|']
    for layout in ('one', 'separate'):
        d = _get(r, 'hardware', layout)
        if d and 'error' not in d:
            procs = ', '.join(f'{k} {v}' for k, v in sorted(d['cpu_pct'].items()))
            after = d.get('late_ticks_after_machine_stall')
            after = f'; {after} after a machine stall' if after is not None else ''
            out.append(f"| {layout} | {d['ticks']} | {d['late_ticks']} ({d['late_pct']} %; "
                       f"whole run {d.get('late_ticks_all')} of {d.get('ticks_all')}{after}) | "
                       f"{_latch_cell(d)} | {d['cpu_graph_pct']} | {d['cpu_simulators_pct']} | "
                       + procs + ' |')
        elif d:
            out.append(f"| {layout} | {d['error']} | | | | | |")
    d = _get(r, 'hardware', 'one', 'bare')
    if d and 'error' not in d:
        threads = ', '.join(f'{k} {v}' for k, v in d['threads_pct'].items())
        ticks = int(d['per_s']['foot_positions'] * d['seconds'])
        out.append(f"| bare floor, one process | {ticks} | | | {d['cpu_pct']} | | "
                   f'threads: {threads} |')
    elif d:
        out.append(f"| bare floor, one process | {d['error']} | | | | | |")
    d = _get(r, 'hardware', 'machine')
    if d and 'error' not in d:
        out += ['', f"The machine's own scheduling latency (`cli/bench_sched.py`, "
                f"{d.get('seconds', 0):g} s alone): {_sched_line(d)}."]
    for layout in ('one', 'separate'):
        d = _get(r, 'hardware', layout, 'machine')
        if d and 'error' not in d:
            out += ['', f'Beside the {layout}-process hardware run: {_sched_line(d)}.']
    out += ['', '| twin | RTF | ticks | missed | late steps | stance / flight (s) | '
            'two-leg landings |', '|---|---|---|---|---|---|---|']
    for key in ('lockstep_one', 'lockstep_recorder', 'lockstep_separate', 'realtime',
                'closed_loop', 'physics', 'lockstep_bare'):
        d = _get(r, 'twin', key)
        if d:
            def f(k):
                v = d.get(k)
                return f'{v:.3f}' if isinstance(v, float) else ('' if v is None else str(v))
            out.append(f"| {key} | {f('rtf')} | {f('ticks')} | {f('missed_ticks')} | "
                       f"{f('late_steps')} | {f('stance_s')} / {f('flight_s')} | "
                       f"{f('two_leg_landings')} |")
    d = _get(r, 'recorder')
    if d and 'error' in d:
        out += ['', f"Recorder: {d['error']}"]
    elif d:
        out += ['', f"Recorder: {d['max_lossless_msgs_per_s']} msg/s with zero loss "
                f"({d['runs'][0]['topics'] if d['runs'] else '?'} contract topics): "
                + '; '.join(
                    f"{x['msgs_per_s']:.0f} msg/s lost {x['lost']}" for x in d['runs']) + '.']
    out += ['', '| target | value | target | met |', '|---|---|---|---|']
    for t in r['targets'].values():
        mark = {True: 'yes', False: '**no**', None: 'not measured'}[t['met']]
        out.append(f"| {t['label']} | {t['value']} | {t['target']} | {mark} |")
    if r.get('ratios'):
        out += ['', 'Ratios: ' + ', '.join(f'{k} {v}' for k, v in r['ratios'].items()) + '.']
    return '\n'.join(out) + '\n'


def _guarded(fn, *args) -> dict:
    """Run one measurement; a failure is its figure (``error``), not the end of the run."""
    try:
        return fn(*args)
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - report it with the other figures
        return {'error': f'{type(exc).__name__}: {exc}'}


def run(args) -> int:
    only = SECTIONS
    if args.only:
        only = tuple(s.strip() for s in args.only.split(',') if s.strip())
        bad = [s for s in only if s not in SECTIONS]
        if bad:
            print(f'trampoline bench: error: unknown section(s) {", ".join(bad)}; '
                  f'choose from {", ".join(SECTIONS)}', file=sys.stderr)
            return 2
    # the bench's children run on the localhost range (_env), and so does this process:
    # they share one Fast DDS profile, the one recorded below
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if not dds_profile.apply_or_report('trampoline bench'):
        return 2
    q = 0 if args.quick else 1
    steps = {'baseline': 2, 'controller': 2, 'hardware': 3, 'twin': 5, 'recorder': 1}
    progress = Progress(sum(steps[s] for s in only))
    r: dict = {'schema': 1, 'quick': bool(args.quick),
               'date': datetime.datetime.now().isoformat(timespec='seconds'),
               'command': 'trampoline bench' + (' --quick' if args.quick else ''),
               'machine': _machine(),
               'dds_profile': os.environ.get(dds_profile.PROFILE_VAR) or None}
    interrupted = False
    try:
        with tempfile.TemporaryDirectory(prefix='trampoline_bench_') as d:
            tmp = Path(d)
            for kind in ('baseline', 'controller'):
                if kind in only:
                    r[kind] = {}
                    for layout in ('one', 'separate'):
                        progress.step(f'{kind}: {layout} process' +
                                      ('' if layout == 'one' else 'es'))
                        r[kind][layout] = _guarded(_latency, kind, layout,
                                                   SECONDS['latency'][q], tmp, progress)
            if 'hardware' in only:
                r['hardware'] = {}
                progress.step("hardware: the machine's own scheduling latency")
                r['hardware']['machine'] = _guarded(_machine_sched, SECONDS['sched'][q], tmp,
                                                    progress)
                for layout in ('one', 'separate'):
                    progress.step(f'hardware: {layout} process' +
                                  ('' if layout == 'one' else 'es'))
                    r['hardware'][layout] = _guarded(_hardware, layout,
                                                     SECONDS['hardware'][q], tmp, progress,
                                                     SECONDS['hardware_bare'][q])
            if 'twin' in only:
                r['twin'] = _guarded(_twin, bool(args.quick), tmp, progress)
            if 'recorder' in only:
                progress.step('recorder')
                r['recorder'] = _guarded(_recorder, SECONDS['recorder'][q], tmp, progress)
    except KeyboardInterrupt:
        interrupted = True
        print('\ntrampoline bench: interrupted; figures so far:', file=sys.stderr)
    sys.stderr.write('\n')
    r['ratios'] = _ratios(r)
    r['targets'] = _targets(r)
    r['wall_s'] = round(time.monotonic() - progress.t0, 1)
    _print(r)
    if args.markdown:
        write_output(args.markdown, markdown(r), 'markdown')
    if args.json:
        write_output(args.json, json.dumps(r, indent=2, sort_keys=True) + '\n', 'json')
    return 130 if interrupted else 0


def write_output(path: str, text: str, label: str) -> None:
    """Write ``text`` to ``path`` (its directory made), or to standard output for ``-``."""
    if path == '-':
        sys.stdout.write(text)
        return
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(text)
    print(f'  {label}: {path}')
