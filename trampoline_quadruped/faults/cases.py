"""
The fault cases of issue 12, each against the whole running graph.

Every case returns a :class:`Result` (the row of docs/RELIABILITY.md and the figures it
was made from) and raises :class:`~.harness.CaseFailed` when a claim does not hold.
Detection times in the twin are simulated time between message stamps (lockstep: they do
not depend on the machine's speed); on the hardware path (simulated devices on ptys, wall
clock) they are wall time and depend on the machine. ``quick``: the ``make test``
variant (shorter runs and storms); the long one is the issue's (10 s storm, 4 s hops).
"""
from dataclasses import asdict, dataclass, field
import json
from pathlib import Path
import subprocess
import sys
import threading
import time
from typing import Callable, Dict, List

import numpy as np
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from .harness import check, Graph, is_stance, write_yaml
from ..core.robot import load_robot_config
from ..ros.qos import CMD_VEL, FOOT_CONTACTS, FOOT_POSITIONS, SENSOR

ROBOT = load_robot_config()
STANCE = ROBOT.nominal_stance
MS = 1e-6      # ns -> ms
TAP = '/faults/foot_contacts'


@dataclass
class Result:
    """One row of docs/RELIABILITY.md and its figures."""

    name: str
    fault: str
    injected: str
    detected: str
    robot: str
    lost: str
    figures: Dict[str, object] = field(default_factory=dict)
    passed: bool = True
    error: str = ''

    def to_json(self) -> dict:
        return asdict(self)


# -- helpers -------------------------------------------------------------------------------
def _hop(g: Graph, seconds: float) -> None:
    """Let the twin hop ``seconds`` of sim time, not latched."""
    g.run_sim(seconds)
    check(not g.latched(), f'latched before the fault: {g.nodes["foot_mux"].core.reason}')


def _stroke_mm(g: Graph, since_stamp: int) -> float:
    """Vertical range (mm) of the commanded feet since a stamp: hopping is tens of mm."""
    z = [f[:, 2] for _, s, f in list(g.observer.feet) if s > since_stamp]
    return float(np.ptp(np.array(z))) * 1e3 if z else 0.0


def _first_stance_after(g: Graph, stamp: int, timeout_s: float = 30.0):
    """Stamp of the first safe-stance command stamped after ``stamp`` (waits for it)."""
    found = []

    def seen():
        found[:] = [s for _, s, f in list(g.observer.feet) if s > stamp and is_stance(f, STANCE)]
        return bool(found)
    g.wait(seen, timeout_s)
    return min(found) if found else None


def _error_naming(g: Graph, node: str, word: str, since_ns: int, timeout_s: float = 5.0):
    """Wait for an ERROR status of ``node`` whose message names ``word``; its message."""
    found = []

    def seen():
        found[:] = [m for _, lv, m, _ in g.observer.statuses(node, since_ns)
                    if lv == 2 and word in m]
        return bool(found)
    check(g.wait(seen, timeout_s), f'no ERROR from {node} naming {word!r} on /diagnostics')
    return found[0]


def _all_finite(g: Graph, since_stamp: int = 0) -> bool:
    feet = [f for _, s, f in list(g.observer.feet) if s >= since_stamp]
    joints = [q for s, q in list(g.observer.joints) if s >= since_stamp]
    return all(np.all(np.isfinite(f)) for f in feet) and all(
        np.all(np.isfinite(q)) for q in joints)


def _rtf(g: Graph, seconds_wall: float) -> float:
    """Sim seconds per wall second over ``seconds_wall``."""
    t0, w0 = g.sim_time_ns(), time.monotonic()
    time.sleep(seconds_wall)
    return (g.sim_time_ns() - t0) * 1e-9 / (time.monotonic() - w0)


# -- the twin ------------------------------------------------------------------------------
def generator_sigkill(quick: bool, workdir: Path) -> Result:
    """SIGKILL the gait generator's process mid-hop; restart it; ~/reset."""
    with Graph('sim', exclude=('gait_generator',), imu_subscribers=5) as g:
        g.start_process('gait_generator')
        _hop(g, 2.5 if quick else 4.0)
        mux = g.nodes['foot_mux']
        last = mux._answered['gait']
        t_wall = time.monotonic_ns()
        g.kill('gait_generator')
        check(g.wait(g.latched, 60), 'no safe stance after the gait generator died')
        check('gait stale' in mux.core.reason, mux.core.reason)
        first = _first_stance_after(g, last)
        check(first is not None, 'no safe stance command on /foot_positions')
        detected_ms = (first - last) * MS
        check(detected_ms <= 50.0, f'safe stance {detected_ms:.0f} ms after the last gait '
              'output (> 50 ms)')
        msg = _error_naming(g, 'foot_mux', 'gait', t_wall)
        g.start_process('gait_generator')
        check(g.wait(lambda: mux._answered['gait'] > last, 60),
              'the restarted gait generator never answered')
        res = g.call_trigger('/foot_mux/reset')
        check(res.success, res.message)
        t_reset = g.sim_time_ns()
        g.run_sim(2.0 if quick else 4.0)
        check(not g.latched(), f'latched again after the reset: {mux.core.reason}')
        stroke = _stroke_mm(g, t_reset + int(0.5e9))
        check(stroke > 10.0, f'no hopping after the reset (feet z range {stroke:.1f} mm)')
        missed = g.nodes['sim_bridge'].missed_ticks
    return Result('generator_sigkill', 'a generator process dies',
                  'SIGKILL of `gait_generator` (own process) mid-hop; restarted, '
                  '`/foot_mux/reset`',
                  f'{detected_ms:.0f} ms (sim) after its last output; ERROR `{msg}`',
                  f'safe stance until the reset; hopping again after it (feet z range '
                  f'{stroke:.0f} mm)',
                  f'{missed} twin ticks stepped unanswered (lockstep deadline) while the '
                  'mux waited for the dead input',
                  {'detected_ms': detected_ms, 'missed_ticks': missed, 'stroke_mm': stroke})


class _Tap:
    """Relay /foot_contacts to the remapped controller until cut (a dead board)."""

    def __init__(self, g: Graph):
        self.node = g.node('faults_contacts_tap')
        self.pub = self.node.create_publisher(JointState, TAP, SENSOR)
        self.cut = False
        self.relayed = 0
        self.node.create_subscription(JointState, FOOT_CONTACTS, self._on, SENSOR, raw=True)

    def _on(self, buf: bytes) -> None:
        if not self.cut:
            self.pub.publish(buf)
            self.relayed += 1


def contacts_stop(quick: bool, workdir: Path) -> Result:
    """/foot_contacts stops while /imu/data goes on (a dead board or driver), in the twin."""
    remap = {n: [(FOOT_CONTACTS, TAP)] for n in
             ('gait_generator', 'balance_generator', 'motion_generator', 'foot_mux')}
    with Graph('sim', remap=remap) as g:
        tap = _Tap(g)
        _hop(g, 2.0 if quick else 4.0)
        mux = g.nodes['foot_mux']
        t_wall = time.monotonic_ns()
        tap.cut = True
        last = mux._contacts_ns
        check(g.wait(g.latched, 60), 'no safe stance after /foot_contacts stopped')
        check('/foot_contacts stale' in mux.core.reason, mux.core.reason)
        first = _first_stance_after(g, last)
        detected_ms = (first - last) * MS
        limit_ms = mux.core.params.contacts_timeout * 1e3
        check(detected_ms <= limit_ms + 15.0, f'safe stance {detected_ms:.0f} ms after the '
              f'last contacts (> contacts_timeout {limit_ms:.0f} ms + a tick + the watchdog)')
        msg = _error_naming(g, 'foot_mux', '/foot_contacts', t_wall)
        # the gait must not have hopped on: every command after the latch is the stance
        after = [f for _, s, f in list(g.observer.feet) if s >= first]
        check(all(is_stance(f, STANCE) for f in after), 'a hop command after the latch')
        tap.cut = False
        check(g.wait(lambda: mux._contacts_ns is not None and mux._contacts_ns > last, 30),
              'contacts did not come back')
        res = g.call_trigger('/foot_mux/reset')
        check(res.success and '/foot_contacts' in res.message, res.message)
        t_reset = g.sim_time_ns()
        g.run_sim(2.0)
        check(not g.latched(), mux.core.reason)
        stroke = _stroke_mm(g, t_reset + int(0.5e9))
    return Result('contacts_stop', '`/foot_contacts` stops, `/imu/data` goes on',
                  'a relay between the twin and the four controller nodes stops '
                  'forwarding `/foot_contacts` mid-hop',
                  f'{detected_ms:.0f} ms (sim) after the last contacts message '
                  f'(`contacts_timeout` {limit_ms:.0f} ms after the first IMU sample without '
                  f'them); ERROR `{msg}`',
                  f'safe stance, no hop command after it; `/foot_mux/reset` once contacts '
                  f'are back: hopping (feet z range {stroke:.0f} mm)',
                  'none (the controller ran on no stale contacts)',
                  {'detected_ms': detected_ms, 'stroke_mm': stroke})


def clock_back(quick: bool, workdir: Path) -> Result:
    """Restart the twin: /clock goes back to 0 under the running controller."""
    with Graph('sim') as g:
        _hop(g, 2.0 if quick else 3.0)
        mux = g.nodes['foot_mux']
        mot = g.nodes['motion_generator']
        # a teleop's last command just before the restart (cmd_timeout 0.5 s)
        from geometry_msgs.msg import Twist
        from ..ros.qos import RELIABLE
        teleop = g.node('faults_teleop').create_publisher(Twist, CMD_VEL, RELIABLE)
        check(g.wait(lambda: teleop.get_subscription_count() >= 1, 10), 'no /cmd_vel match')
        cmd = Twist()
        cmd.linear.x = 0.05
        n0 = mot.counters['cmd_received']
        teleop.publish(cmd)
        check(g.wait(lambda: mot.counters['cmd_received'] > n0, 10), '/cmd_vel not received')
        before = g.sim_time_ns()
        old = g.nodes.pop('sim_bridge')
        g.executor.remove_node(old)
        old.close()
        old.destroy_node()
        from ..nodes.sim_bridge import SimBridge
        cli = ['--ros-args'] + [a for f in g.files for a in ('--params-file', f)]
        new = SimBridge(context=g.ctx, cli_args=cli)
        g.nodes['sim_bridge'] = new
        g.executor.add_node(new)
        check(g.wait(g.latched, 60), 'the mux did not notice the clock going back')
        check('time jumped back' in mux.core.reason, mux.core.reason)
        check(g.crash is None, f'crash: {g.crash!r}')
        gait = g.nodes['gait_generator'].core
        jumps = dict(getattr(gait, 'events', {})).get('time_jumps', 0)
        res = g.call_trigger('/foot_mux/reset')
        check(res.success, res.message)
        # 1 s into the new time line the command (sent at >= 2 s of the old one) is more
        # than cmd_timeout (0.5 s) old in fact: is it still in force?
        check(g.wait(lambda: new.sim_time_s > 1.0, 120), 'the new twin did not run')
        held = mot.core.command_at(mot.get_clock().now().nanoseconds * 1e-9)[0]
        motion_jumps = mot.core.time_jumps
        check(g.wait(lambda: new.sim_time_s > 2.5, 120), 'the new twin did not run')
        check(not g.latched(), mux.core.reason)
        # the new time line's commands (stamps from 0 again), after the first second
        tail = [f[:, 2] for _, s, f in list(g.observer.feet)[-300:] if s > int(1.0e9)]
        stroke = float(np.ptp(np.array(tail))) * 1e3 if tail else 0.0
    result = Result(
        'clock_back', 'sim time jumps backwards (a `/clock` restart)',
        f'the twin (`sim_bridge`) replaced by a new one at t = 0 after {before * 1e-9:.1f} s',
        'the first IMU sample of the new time line: ERROR `SAFE STANCE: time jumped back ...`',
        f'no crash; the mux latched the stance and dropped its stamp history; the gait '
        f'counted {jumps} time jump(s) (dt = 0); after `/foot_mux/reset` it runs on the new '
        f'time line (feet z range {stroke:.0f} mm); the last `/cmd_vel` (0.05 m/s, sent just '
        f'before the restart) {"is STILL in force" if held else "was dropped"} 1 s into '
        f'the new time line (motion_generator counted {motion_jumps} time jump(s))', 'none',
        {'gait_time_jumps': jumps, 'motion_time_jumps': motion_jumps, 'stroke_mm': stroke,
         'held_cmd_vx': held})
    if held or not motion_jumps:
        result.passed = False
        result.error = ('motion_generator holds the last /cmd_vel after time went back: '
                        f'{held} m/s still in force 1 s into the new time line' if held else
                        'motion_generator dropped the last /cmd_vel but counted no time jump')
    return result


def second_publisher(quick: bool, workdir: Path) -> Result:
    """Add a stray teleop: a second publisher on /cmd_vel and one on /foot_positions."""
    from geometry_msgs.msg import PolygonStamped, Twist
    from ..ros.qos import RELIABLE
    with Graph('sim') as g:
        _hop(g, 1.0)
        t_wall = time.monotonic_ns()
        stray = g.node('stray_teleop')
        teleop = g.node('teleop')
        teleop.create_publisher(Twist, CMD_VEL, RELIABLE)
        stray.create_publisher(Twist, CMD_VEL, RELIABLE)
        stray.create_publisher(PolygonStamped, FOOT_POSITIONS, RELIABLE)
        found = {}

        def warned():
            for node, topic in (('motion_generator', CMD_VEL), ('foot_mux', FOOT_POSITIONS)):
                for t, lv, m, _ in g.observer.statuses(node, t_wall):
                    if lv == 1 and f'2 publishers on {topic}' in m:
                        found.setdefault(node, ((t - t_wall) * 1e-9, m))
            return len(found) == 2
        check(g.wait(warned, 10), f'no WARN with the publisher count: {found}')
        worst = max(v[0] for v in found.values())
        check(not g.latched(), 'a second publisher latched the stance')
    return Result('second_publisher', 'a second publisher on `/cmd_vel` / `/foot_positions`',
                  'a stray node advertises both topics beside a teleop on `/cmd_vel`',
                  f'{worst:.1f} s (wall; diagnostics run at 1 Hz): WARN '
                  f'`{found["motion_generator"][1]}`, `{found["foot_mux"][1]}`',
                  'keeps hopping; the warning names the count', 'none',
                  {'detected_s': worst})


def cmd_vel_flood(quick: bool, workdir: Path) -> Result:
    """/cmd_vel at 5 kHz, half NaN/inf, from a process of its own."""
    seconds = 3.0 if quick else 10.0
    with Graph('sim') as g:
        _hop(g, 1.5)
        base = _rtf(g, 2.0)
        t_stamp = g.sim_time_ns()
        mot = g.nodes['motion_generator']
        rej0 = mot.core.rejected_commands
        rec0 = mot.counters['cmd_received']
        proc = subprocess.Popen([sys.executable, '-m', 'trampoline_quadruped.faults.flood',
                                 '--rate', '5000', '--seconds', str(seconds), '--bad', '0.5'],
                                stdout=subprocess.PIPE, text=True)
        try:
            check(g.wait(lambda: mot.counters['cmd_received'] > 100, 30), 'no flood arrived')
            during = _rtf(g, min(2.0, seconds - 0.5))
            out, _ = proc.communicate(timeout=seconds + 60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        sent = json.loads(out.strip().splitlines()[-1])
        g.run_sim(0.5)
        rejected = mot.core.rejected_commands - rej0
        received = mot.counters['cmd_received'] - rec0
        check(_all_finite(g, t_stamp), 'a non-finite command reached /foot_positions or '
              '/joint_states')
        check(not g.latched(), g.nodes['foot_mux'].core.reason if g.latched() else '')
        check(rejected > 0, 'no NaN/inf command was rejected')
        ratio = during / base if base > 0 else 0.0
    result = Result(
        'cmd_vel_flood', '`/cmd_vel` flooded, half NaN/inf',
        f'a process publishes {sent["sent"]} Twists in {sent["seconds"]:.1f} s '
        f'({sent["rate_hz"]:.0f} Hz, {sent["bad"]} NaN/inf)',
        f'every NaN/inf taken rejected and counted ({rejected} `cmd_rejected` of {received} '
        '`cmd_received`)',
        f'kept hopping; twin tick rate {ratio:.2f} x the rate before (lockstep '
        f'{base:.2f} -> {during:.2f} x real time on this machine); all `/foot_positions` and '
        '`/joint_states` finite',
        f'{sent["sent"] - received} of the {sent["sent"]} commands superseded unseen (keep '
        f'last 1: only the latest counts) and the {rejected} rejected ones',
        {'rtf_before': base, 'rtf_during': during, 'received': received, 'rejected': rejected,
         **sent})
    if ratio <= 0.5:
        result.passed = False
        result.error = (f'tick rate fell to {ratio:.2f} of the rate before under the '
                        '/cmd_vel flood')
    return result


def param_storm(quick: bool, workdir: Path) -> Result:
    """100 SetParameters/s on balance_generator, half invalid."""
    seconds = 2.0 if quick else 10.0
    with Graph('sim') as g:
        _hop(g, 1.5)
        base = _rtf(g, 2.0)
        client_node = g.node('faults_param_storm')
        cli = client_node.create_client(SetParameters, '/balance_generator/set_parameters')
        check(cli.wait_for_service(timeout_sec=10), 'no parameter service')
        bal = g.nodes['balance_generator']
        futures = []
        t0 = time.monotonic()
        n = 0
        while time.monotonic() - t0 < seconds:
            if n % 2 == 0:
                value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                       double_value=0.2 + 0.001 * (n % 50))
            elif n % 4 == 1:
                value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                       double_value=5.0)          # out of range
            else:
                value = ParameterValue(type=ParameterType.PARAMETER_STRING,
                                       string_value='fast')       # wrong type
            req = SetParameters.Request(parameters=[ParameterMsg(name='k_py', value=value)])
            futures.append((n, value, cli.call_async(req)))
            n += 1
            time.sleep(max(0.0, t0 + n * 0.01 - time.monotonic()))
        elapsed = time.monotonic() - t0
        check(g.wait(lambda: all(f.done() for _, _, f in futures), 60),
              f'{sum(not f.done() for _, _, f in futures)} requests unanswered')
        ok = bad_refused = 0
        reasons = set()
        last_valid = None
        for i, value, f in futures:
            r = f.result().results[0]
            if i % 2 == 0:
                check(r.successful, f'valid k_py refused: {r.reason}')
                ok += 1
                last_valid = value.double_value
            else:
                check(not r.successful and r.reason, 'an invalid k_py was accepted')
                bad_refused += 1
                reasons.add(r.reason.split(':')[0][:60])
        check(abs(bal.core.params.k_py - last_valid) < 1e-12,
              f'k_py is {bal.core.params.k_py}, the last valid was {last_valid}')
        during = _rtf(g, 1.0)
        check(not g.latched(), g.nodes['foot_mux'].core.reason if g.latched() else '')
    rate = n / elapsed
    return Result('param_storm', 'parameter storm on `balance_generator`',
                  f'{n} SetParameters requests of `k_py` in {elapsed:.1f} s ({rate:.0f}/s) '
                  'from a client node; half invalid (out of range, or a string)',
                  f'each invalid one refused at once with a reason ({bad_refused}; e.g. '
                  f'{sorted(reasons)[0]!r})',
                  f'kept hopping; {ok} valid values applied (the last one in force); tick '
                  f'rate {base:.2f} x real time before, {during:.2f} after',
                  'none', {'requests': n, 'valid': ok, 'refused': bad_refused,
                           'rtf_before': base, 'rtf_after': during})


CASES: Dict[str, Callable[[bool, Path], Result]] = {
    'generator_sigkill': generator_sigkill,
    'contacts_stop': contacts_stop,
    'clock_back': clock_back,
    'second_publisher': second_publisher,
    'cmd_vel_flood': cmd_vel_flood,
    'param_storm': param_storm,
}


# -- the hardware path against the simulated devices ---------------------------------------
class _Devices:
    """
    The three simulated devices on ptys in a process of their own, feet pressed.

    ``python -m trampoline_quadruped.hw.simulators --control``: the faults go in as
    commands on its stdin (:func:`~..hw.simulators.control`), so the 1 kHz foot frames and
    the servo bus do not share this process's interpreter with the graph.
    """

    def __init__(self, workdir: Path, protocol: str = 'dynamixel2'):
        self.ports = Path(workdir) / 'ports.yaml'
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'trampoline_quadruped.hw.simulators', '--ports-yaml',
             str(self.ports), '--control', '--protocol', protocol],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        first = self.proc.stdout.readline()
        check('ports in' in first, f'the device simulators did not start: {first!r}')

    def cmd(self, line: str) -> str:
        """Send one command; its answer (``ok ...``), CaseFailed on an error."""
        self.proc.stdin.write(line + '\n')
        self.proc.stdin.flush()
        answer = self.proc.stdout.readline().strip()
        check(answer.startswith('ok'), f'simulator command {line!r}: {answer}')
        return answer[3:]

    def get(self, dev: str, attr: str):
        """Read an attribute of a simulated device."""
        import ast
        return ast.literal_eval(self.cmd(f'? {dev} {attr}'))

    def torque(self) -> list:
        return list(self.get('bus', 'torque').values())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.stdin.close()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _hardware(workdir: Path, devices: _Devices, sections: Dict[str, Dict]) -> Graph:
    extra = write_yaml(Path(workdir) / 'case.yaml', sections)
    return Graph('hardware', params=[str(devices.ports), extra])


#: the hardware cases on a shared 2-core machine: the simulators (1 kHz foot frames, a
#: 12-servo bus, in Python) and the graph in one process each; measured here, with three
#: other jobs on the machine, the graph's executor stalled up to 0.77 s and the foot-switch
#: driver's 200 Hz refresh timer ran at 3-107 Hz (its reader thread publishes changes at
#: once; the feet are pressed, so there are none). The limits not under test are relaxed
#: so the starved machine is not taken for the fault.
RELAXED = {'stale_timeout': 0.3, 'contacts_timeout': 5.0}


def _wait_running(g: Graph, seconds: float, reset: bool = False) -> str:
    """Let the hardware graph run; with ``reset``, release a latch just before the fault."""
    mux = g.nodes['foot_mux']
    check(g.wait(lambda: mux.counters['published'] > 50, 60), 'the hardware graph did not run')
    time.sleep(seconds)
    if reset and g.latched():
        why = mux.core.reason
        g.call_trigger('/foot_mux/reset')
        check(g.wait(lambda: mux._seen_since_ns is not None, 5), 'inputs gone after reset')
        return why
    check(not g.latched(), f'latched before the fault: {mux.core.reason}')
    return ''


def _poll_until(cond: Callable[[], bool], timeout_s: float, period_s: float = 0.002):
    """Wall seconds until ``cond()`` (polled), or None."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if cond():
            return time.monotonic() - t0
        time.sleep(period_s)
    return None


def _reset_and_check_running(g, mux) -> None:
    """Hardware path: ``/foot_mux/reset``, then the mux must stay released for 1 s."""
    res = g.call_trigger('/foot_mux/reset')
    check(res.success, res.message)
    time.sleep(1.0)
    check(not g.latched(), mux.core.reason)


def board_freeze(quick: bool, workdir: Path) -> Result:
    """Freeze the foot-switch board: the same frame again and again, counter stuck."""
    dev = _Devices(workdir)
    try:
        mux_params = {'stale_timeout': 0.3, 'contacts_timeout': 0.3}
        with _hardware(workdir, dev, {'foot_mux': mux_params}) as g:
            pre = _wait_running(g, 1.5 if quick else 3.0, reset=True)
            drv = g.nodes['foot_switch_driver']
            mux = g.nodes['foot_mux']
            dev.cmd('feet frozen 1')
            t0 = time.monotonic()
            driver_s = _poll_until(lambda: drv._problem_kind == 'frozen', 5.0)
            mux_s = _poll_until(g.latched, 5.0)
            check(driver_s is not None, 'the driver never reported the frozen board')
            check(mux_s is not None, 'the mux never fell back to the safe stance')
            mux_s += driver_s
            check('/foot_contacts stale' in mux.core.reason, mux.core.reason)
            msg = _error_naming(g, 'foot_switch_driver', 'frozen', int(t0 * 1e9))
            repeated = drv.parser.repeated_frames
            dev.cmd('feet frozen 0')
            check(g.wait(lambda: drv._problem_kind is None, 5), 'no recovery of the board')
            _reset_and_check_running(g, mux)
    finally:
        dev.close()
    check(driver_s <= 0.2, f'the driver took {driver_s * 1e3:.0f} ms (> 200 ms)')
    return Result('board_freeze', 'foot-switch board frozen (hardware path)',
                  'the simulated board resends its last frame (counter stuck) mid-run',
                  f'driver: {driver_s * 1e3:.0f} ms (wall; `freeze_timeout` 50 ms), ERROR '
                  f'`{msg[:90]}`; mux: safe stance {mux_s * 1e3:.0f} ms after the freeze '
                  '(`contacts_timeout` 0.3 s here: the executor of this loaded machine starves '
                  "the driver's refresh timer; default 40 ms)",
                  'the driver stops publishing `/foot_contacts`, the mux latches '
                  '`/foot_contacts stale`; the board moving again + `/foot_mux/reset`: '
                  'running again', f'{repeated} repeated frames dropped (counted)',
                  {'driver_ms': driver_s * 1e3, 'mux_ms': mux_s * 1e3, 'repeated': repeated,
                   'latched_before_fault': pre or 'no'})


def imu_stall(quick: bool, workdir: Path) -> Result:
    """Stop the IMU stream for 0.5 s (port open), then resume it."""
    dev = _Devices(workdir)
    try:
        with _hardware(workdir, dev, {'foot_mux': {'stale_timeout': 0.2,
                                                   'contacts_timeout': 5.0}}) as g:
            _wait_running(g, 1.5 if quick else 3.0)
            mux = g.nodes['foot_mux']
            drv = g.nodes['imu_driver']
            dev.cmd('imu silent 1')
            t0 = time.monotonic()
            mux_s = _poll_until(g.latched, 5.0)
            check(mux_s is not None, 'the mux never noticed the IMU stall')
            check('imu stale' in mux.core.reason, mux.core.reason)
            msg = _error_naming(g, 'imu_driver', 'no IMU samples', int(t0 * 1e9))
            time.sleep(max(0.0, 0.5 - (time.monotonic() - t0)))
            # Counted once the stall is confirmed (the ERROR above): samples still in the
            # pty when the simulator fell silent must not pass for the stream resuming.
            n_silent = drv.published
            resume_ns = mux._now_ns()
            dev.cmd('imu silent 0')
            resumed = _poll_until(lambda: drv.published > n_silent + 20
                                  and (mux.last_rx_ns['imu'] or 0) > resume_ns, 5.0)
            check(resumed is not None, 'the IMU did not resume')
            _reset_and_check_running(g, mux)
    finally:
        dev.close()
    check(mux_s <= 0.2 + 0.3, f'the mux took {mux_s * 1e3:.0f} ms (stale_timeout 200 ms)')
    return Result('imu_stall', '`/imu/data` stalls and resumes (hardware path)',
                  'the simulated IMU sends nothing for 0.5 s (port open), then streams again',
                  f'mux: safe stance {mux_s * 1e3:.0f} ms after the stall (`stale_timeout` '
                  f'0.2 s here, for the loaded machine; default 30 ms); imu_driver ERROR '
                  f'`{msg}`',
                  'safe stance at once (watchdog, no IMU tick needed); streaming again + '
                  '`/foot_mux/reset`: running', '0.5 s of samples (never sent)',
                  {'mux_ms': mux_s * 1e3})


def _imu_corrupt(rate: float, quick: bool, workdir: Path) -> Result:
    dev = _Devices(workdir)
    seconds = 3.0 if quick else 10.0
    try:
        with _hardware(workdir, dev, {'foot_mux': dict(RELAXED)}) as g:
            _wait_running(g, 1.0)
            drv = g.nodes['imu_driver']
            mux = g.nodes['foot_mux']
            s0, p0 = dict(drv.parser.stats()), drv.published
            a0 = dict(drv.assembler.stats())
            sent0 = dev.get('imu', 'samples')
            i0 = len(g.observer.imu)
            tilt0 = mux.core.counters['tilt']
            dev.cmd(f'imu corrupt_rate {rate}')
            time.sleep(seconds)
            dev.cmd('imu corrupt_rate 0')
            s1, p1 = dict(drv.parser.stats()), drv.published
            a1 = dict(drv.assembler.stats())
            sent = dev.get('imu', 'samples') - sent0
            rpy = np.array([r for _, _, r in list(g.observer.imu)[i0:]], dtype=float)
            corrupted = dev.get('imu', 'bytes_corrupted')
            tilt = mux.core.counters['tilt'] - tilt0
            reason = mux.core.reason
    finally:
        dev.close()
    delta = {k: s1[k] - s0.get(k, 0) for k in s1 if isinstance(s1[k], (int, float))}
    checks = {k: a1[k] - a0.get(k, 0) for k in a1}
    err = np.max(np.abs(rpy), axis=1) if rpy.size else np.zeros(0)
    worst = float(err.max()) if err.size else 0.0
    wrong = int(np.sum(err >= 1e-3))
    published = p1 - p0
    check(delta.get('resyncs', 0) + delta.get('bad_checksum', 0) > 0, 'nothing counted')
    result = Result(
        f'imu_corrupt_{round(rate * 100)}', f'IMU bytes corrupted at {rate * 100:g} % '
        '(hardware path)',
        f'the simulated IMU replaces each byte by a random one with probability {rate:g} '
        f'for {seconds:g} s ({corrupted} bytes)',
        f'{delta.get("bad_checksum", 0)} bad checksums, {delta.get("resyncs", 0)} resyncs, '
        f'{checks["rejected_quat_norm"] + checks["rejected_angle_mismatch"]} '
        'quaternions with a matching sum rejected (norm, 0x53 angles) counted by imu_driver',
        f'{"no" if tilt == 0 else tilt} tilt latch; {wrong} of {len(err)} published samples '
        f'with a wrong attitude (max error {np.degrees(worst):.1f} deg; the device is '
        f'level); mux: {"latched: " + reason if reason else "not latched"}',
        f'{sent - published} of {sent} samples ({(sent - published) / max(sent, 1):.0%}) not '
        'published (a burst with a corrupt frame is dropped whole, and so is one whose '
        'quaternion fails its checks)',
        {'sent': sent, 'published': published, 'wrong_attitude': wrong,
         'worst_deg': np.degrees(worst), **{f'parser_{k}': v for k, v in delta.items()},
         **checks})
    problems = []
    if tilt or 'tilt' in reason:
        problems.append(f'a false tilt latch: {reason}')
    if wrong:
        problems.append(f'{wrong} wrong attitude(s) published, up to {np.degrees(worst):.1f} '
                        'deg: a corrupt quaternion frame passed the 8-bit sum, its norm check '
                        'and the 0x53 comparison')
    if problems:
        result.passed, result.error = False, '; '.join(problems)
    return result


def imu_corrupt_1(quick: bool, workdir: Path) -> Result:
    """IMU bytes corrupted at 1 %."""
    return _imu_corrupt(0.01, quick, workdir)


def imu_corrupt_10(quick: bool, workdir: Path) -> Result:
    """IMU bytes corrupted at 10 %."""
    return _imu_corrupt(0.10, quick, workdir)


def servo_unplug(quick: bool, workdir: Path) -> Result:
    """Unplug the servo bus adapter mid-run, plug it back, ~/enable."""
    dev = _Devices(workdir)
    # (command_timeout relaxed from 0.1 s: on this loaded machine a starved mux must not
    # latch torque off before the fault; the timeout has its own node test)
    servo = {'auto_enable': False, 'command_timeout': 0.5}
    try:
        with _hardware(workdir, dev, {'foot_mux': dict(RELAXED),
                                      'servo_bus_driver': servo}) as g:
            drv = g.nodes['servo_bus_driver']
            _wait_running(g, 1.5)
            res = g.call_trigger('/servo_bus_driver/enable')
            check(res.success, res.message)
            check(g.wait(lambda: any(dev.torque()), 10),
                  f'torque never came on ({drv.supervisor.state}: {drv.supervisor.reason})')
            w0 = dev.get('bus', 'bytes_written')
            t0 = time.monotonic()
            dev.cmd('bus unplug')
            down_s = _poll_until(lambda: not drv.bus.transport.connected, 5.0)
            check(down_s is not None, 'the driver did not notice the unplug')
            msg = _error_naming(g, 'servo_bus_driver', 'port down', int(t0 * 1e9))
            latch_s = _poll_until(lambda: drv.supervisor.state == 'latched', 1.0)
            check(latch_s is not None, 'the port loss did not latch torque off')
            latch_s += down_s
            time.sleep(0.5)
            dev.cmd('bus replug')
            up_s = _poll_until(lambda: drv.bus.transport.connected, 10.0)
            check(up_s is not None, 'the driver did not reopen the port')
            time.sleep(0.5)
            torque_back_without_enable = any(dev.torque())
            state_after = drv.supervisor.state
            reason_after = drv.supervisor.reason
            res = g.call_trigger('/servo_bus_driver/enable')
            check(res.success, res.message)
            on_s = _poll_until(lambda: all(dev.torque()), 5.0)
            check(on_s is not None, 'torque did not return after ~/enable')
            w1 = dev.get('bus', 'bytes_written')
    finally:
        dev.close()
    result = Result('servo_unplug', 'servo bus unplugged mid-run, replugged (hardware path)',
                    'the simulated bus adapter closes its pty and removes its link for 0.5 s',
                    f'{down_s * 1e3:.0f} ms (wall): ERROR `{msg[:48]}...`; torque latched '
                    f'off {latch_s * 1e3:.0f} ms after the unplug',
                    f'port reopened {up_s:.1f} s after the replug; torque '
                    f'{"came back WITHOUT" if torque_back_without_enable else "stayed"}'
                    f'{"" if torque_back_without_enable else " off until"} `~/enable` '
                    f'(state `{state_after}`: {reason_after}; the same with `auto_enable: '
                    'true`, node test); after `~/enable` all 12 servos torque on',
                    'the commands of the 0.5 s unplugged (nowhere to send them)',
                    {'down_ms': down_s * 1e3, 'latch_ms': latch_s * 1e3, 'reopen_s': up_s,
                     'bytes': w1 - w0,
                     'torque_back_without_enable': torque_back_without_enable})
    if torque_back_without_enable or state_after != 'latched':
        result.passed = False
        result.error = ('torque returned after the replug without ~/enable, or the driver '
                        f'was not latched (state {state_after})')
    return result


def servo_hw_error(quick: bool, workdir: Path) -> Result:
    """Make a servo report a hardware error (overheating) mid-run."""
    dev = _Devices(workdir)
    try:
        with _hardware(workdir, dev, {'foot_mux': dict(RELAXED)}) as g:
            drv = g.nodes['servo_bus_driver']
            _wait_running(g, 1.5)
            check(g.wait(lambda: any(dev.torque()), 10), 'torque never came on')
            t0 = time.monotonic()
            dev.cmd('bus fault 5 4')
            latch_s = _poll_until(lambda: 'hardware error' in drv.supervisor.reason, 5.0)
            check(latch_s is not None, 'the hardware error did not latch torque off')
            off_s = _poll_until(lambda: not any(dev.torque()), 5.0)
            check(off_s is not None, 'torque stayed on')
            msg = _error_naming(g, 'servo_bus_driver', 'hardware error', int(t0 * 1e9))
            time.sleep(0.5)
            check(drv.supervisor.state == 'latched', drv.supervisor.state)
            res = g.call_trigger('/servo_bus_driver/enable')
            check(res.success, res.message)
            on_s = _poll_until(lambda: all(dev.torque()), 10.0)
    finally:
        dev.close()
    return Result('servo_hw_error', 'servo hardware error (hardware path)',
                  'servo id 5 of the simulated bus reports overheating (Dynamixel hardware '
                  'alert) and drops its torque',
                  f'{latch_s * 1e3:.0f} ms (wall): ERROR `{msg}`',
                  'torque off on all 12 servos, latched; `~/enable` reboots id 5 and torque '
                  f'returns ({"after " + format(on_s, ".1f") + " s" if on_s else "NOT"})',
                  'none (the goal is written again on enable)',
                  {'latch_ms': latch_s * 1e3, 'enable_s': on_s})


CASES.update({
    'board_freeze': board_freeze,
    'imu_stall': imu_stall,
    'imu_corrupt_1': imu_corrupt_1,
    'imu_corrupt_10': imu_corrupt_10,
    'servo_unplug': servo_unplug,
    'servo_hw_error': servo_hw_error,
})


# -- the recorder --------------------------------------------------------------------------
def _segments(bag: Path):
    """(complete segment paths, the .part paths) of a single-file bag ``bag``."""
    done = sorted(bag.parent.glob(bag.stem + '*.mcap'), key=lambda p: (len(p.name), p.name))
    part = sorted(bag.parent.glob(bag.stem + '*.mcap.part'))
    return done, part


def _mcap_imu_stamps(path: Path, tolerate_damage: bool = False) -> set:
    """IMU stamps in one MCAP file, read by the ``mcap`` library (independent reader)."""
    from mcap.reader import make_reader
    from ..ros import cdr as _cdr
    out = set()
    with open(path, 'rb') as f:
        reader = make_reader(f) if not tolerate_damage else None
        if reader is None:
            from mcap.stream_reader import StreamReader
            from mcap.records import Channel, Message
            channels = {}
            try:
                for rec in StreamReader(f, skip_magic=False).records:
                    if isinstance(rec, Channel):
                        channels[rec.id] = rec.topic
                    elif isinstance(rec, Message) and channels.get(rec.channel_id) == '/imu/data':
                        sec, nsec, *_ = _cdr.decode_imu(rec.data)
                        out.add(_cdr.stamp_ns(sec, nsec))
            except Exception:  # noqa: BLE001 - a torn tail ends the readable part
                pass
            return out
        for _, channel, message in reader.iter_messages(topics=['/imu/data']):
            sec, nsec, *_ = _cdr.decode_imu(message.data)
            out.add(_cdr.stamp_ns(sec, nsec))
    return out


SEQUENCE_TOPIC = '/faults/sequence'


class _Sequence:
    """
    A reliable std_msgs/UInt32 counter at 200 Hz (wall) on :data:`SEQUENCE_TOPIC`.

    The sensor topics are best effort: a sample may be lost between processes (a full
    shared-memory port while the recorder's process waits for a core), and that is the
    middleware's loss, not the recorder's. A reliable topic recorded beside them is
    retransmitted instead, so a gap in it inside the finished segments is the recorder's
    own loss, exactly, with no tolerance.
    """

    def __init__(self, g: Graph):
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from std_msgs.msg import UInt32
        self._msg = UInt32
        self._node = g.node('faults_sequence')
        # depth 1000 (5 s): a reliable KEEP_LAST writer drops what the reader has not
        # acknowledged once its history is full (depth 10 lost 44 of 60 messages in a 0.3 s
        # SIGSTOP of the recorder, measured), and that would be the writer's loss
        self._pub = self._node.create_publisher(UInt32, SEQUENCE_TOPIC, QoSProfile(
            depth=1000, reliability=ReliabilityPolicy.RELIABLE))
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='faults-sequence', daemon=True)
        self._thread.start()

    def _run(self) -> None:
        period, nxt = 0.005, time.monotonic()
        while not self._stop.is_set():
            try:
                self._pub.publish(self._msg(data=self.sent))
            except Exception:  # noqa: BLE001 - the graph was torn down under a failed case
                return
            self.sent += 1
            nxt += period
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def matched(self) -> bool:
        """Whether a subscriber (the recorder, once it has discovered the topic) matched."""
        return self._pub.get_subscription_count() > 0


def _recorder_topics() -> list:
    from ..core.params_recording import CONTRACT_TOPICS
    return list(CONTRACT_TOPICS) + [SEQUENCE_TOPIC]


def _mcap_sequence(path: Path) -> list:
    """Read the :data:`SEQUENCE_TOPIC` values of one finished MCAP file, in file order."""
    from mcap.reader import make_reader
    from ..recording.cdr import CdrReader
    with open(path, 'rb') as f:
        return [CdrReader(message.data).uint32() for _, _, message in
                make_reader(f).iter_messages(topics=[SEQUENCE_TOPIC])]


def _sequence_gaps(values: list) -> str:
    """'' if ``values`` run on without a gap or repeat, else where they do not."""
    bad = [(a, b) for a, b in zip(values, values[1:]) if b != a + 1]
    return ', '.join(f'{a} -> {b}' for a, b in bad[:8])


def _observed_imu(g: Graph, lo: int, hi: int) -> set:
    return {s for _, s, _ in list(g.observer.imu) if lo <= s <= hi}


def _runs_ms(stamps: set, origin: int, gap_ns: int = 6_000_000) -> str:
    """Format runs of consecutive stamps as 'a-b (n)' in ms after ``origin`` (a loss)."""
    runs: List[List[int]] = []
    for s in sorted(stamps):
        if runs and s - runs[-1][1] <= gap_ns:
            runs[-1][1] = s
            runs[-1][2] += 1
        else:
            runs.append([s, s, 1])
    return ', '.join(f'{(a - origin) * 1e-6:.0f}-{(b - origin) * 1e-6:.0f} ({n})'
                     for a, b, n in runs[:8]) + (' ...' if len(runs) > 8 else '')


def _last_values(g: Graph, node: str) -> Dict:
    st = g.observer.statuses(node)
    return st[-1][3] if st else {}


def recorder_sigkill(quick: bool, workdir: Path) -> Result:
    """SIGKILL the recorder process mid-run (1 s segments)."""
    bag = Path(workdir) / 'kill' / 'run.mcap'
    bag.parent.mkdir(parents=True, exist_ok=True)
    with Graph('sim') as g:
        seq = _Sequence(g)
        g.start_process('mcap_recorder', overrides={'output': str(bag), 'max_duration': 1.0,
                                                    'flush_period': 0.5,
                                                    'topics': _recorder_topics()})
        check(g.wait(lambda: g.observer.count_subscribers('/imu/data') >= 6, 60),
              'the recorder did not subscribe')
        # the counter is not a contract topic: the recorder subscribes once it discovers it
        check(g.wait(seq.matched, 30), f'the recorder did not subscribe {SEQUENCE_TOPIC}')
        g.run_sim(3.6 if quick else 6.6)
        # the recorder (its own process, its own clock) may lag the twin: kill it once it
        # has finished two segments at least
        check(g.wait(lambda: len(_segments(bag)[0]) >= 2, 60), 'fewer than 2 segments')
        kill_stamp = g.sim_time_ns()
        g.kill('mcap_recorder')
        done, part = _segments(bag)
        check(len(done) >= 2, f'segments before the kill: {[p.name for p in done]}')
        # one open segment, or none: a kill between a rotation's rename and the next
        # message (the writer opens the next segment on it) leaves only finished ones
        check(len(part) <= 1, f'open segments: {[p.name for p in part]}')
        seq.stop()
        complete = set()
        ends = []
        sequence = []
        for p in done:
            stamps = _mcap_imu_stamps(p)           # raises on a damaged file
            # (the first segment may end before discovery matched /imu/data)
            check(stamps or p == done[0], f'{p.name}: no /imu/data')
            complete |= stamps
            ends.append(max(stamps, default=0))
            sequence += _mcap_sequence(p)
        # the recorder's own loss: none at all inside the finished segments (how many there
        # are depends on the machine: a reliable stream held up in a stall of the recorder
        # resumes only once the middleware has repaired it; docs/recording.md)
        check(len(sequence) > 0, f'no {SEQUENCE_TOPIC} message in the finished segments')
        gaps = _sequence_gaps(sequence)
        check(not gaps, f'{SEQUENCE_TOPIC} (reliable) has gaps inside the finished '
              f'segments: {gaps}')
        partial = _mcap_imu_stamps(part[0], tolerate_damage=True) if part else set()
        lo = min(complete)
        seen = _observed_imu(g, lo, kill_stamp)
        lost = seen - complete - partial
        # best-effort QoS (the sensor topics) may lose a sample in transit anywhere: that is
        # the middleware's, not the kill's (the reliable sequence above shows the recorder
        # lost nothing); what the kill may cost is the open segment's. Reported, and bounded
        # only against a gross fault (half the samples: a topic not recorded for seconds).
        inside = {s for s in lost if s <= max(complete)}
        where = (f'{_runs_ms(inside, lo)} ms of sim time after the first recorded; segments '
                 f'end at {[round((e - lo) * 1e-6) for e in ends]} ms; last status of the '
                 f'recorder: {_last_values(g, "mcap_recorder")}')
        check(len(inside) <= 0.5 * len(seen),
              f'{len(inside)} IMU samples missing inside the finished segments ({where})')
        lost -= inside
        from ..recording.reader import bag_info
        info = bag_info(bag)
        part_info = [s for s in info.segments if s.path.name.endswith('.part')]
    counted = part_info[0].message_count if part_info else 0
    state = ('UNFINISHED' if part_info and part_info[0].unfinished else
             'DAMAGED' if part_info and part_info[0].problem else 'not listed')
    return Result('recorder_sigkill', 'recorder killed mid-run',
                  f'SIGKILL of `mcap_recorder` (own process, 1 s segments) after '
                  f'{kill_stamp * 1e-9:.1f} s of sim time',
                  f'`trampoline bag info` lists the `.part` as {state} and counts its '
                  f'{counted} readable messages (nothing to detect at run time: the '
                  'recorder is gone)',
                  f'the robot is unaffected; {len(done)} finished segments intact (read by '
                  'the `mcap` library); ' + ('the open one readable up to its last flushed '
                                             'chunk' if part else 'killed between two '
                                             'segments, none open'),
                  f'{len(lost)} of {len(seen)} IMU samples in the open segment after its '
                  f'last flush (`flush_period` 0.5 s here; default 1 s); none of '
                  f'{len(sequence)} messages of a reliable 200 Hz counter inside the '
                  f'finished segments; {len(inside)} IMU samples there (best-effort QoS, '
                  'lost in transit between processes' + (f': {where}' if inside else '') + ')',
                  {'segments': len(done), 'lost_imu': len(lost), 'seen_imu': len(seen),
                   'part_readable_imu': len(partial), 'lost_in_transit': len(inside),
                   'sequence_recorded': len(sequence)})


def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir(parents=True, exist_ok=True)
    try:
        r = subprocess.run(['mount', '-t', 'tmpfs', '-o', f'size={size}', 'tmpfs', str(path)],
                           capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return r.returncode == 0


def _fsize_limit(limit: int):
    def preexec():
        import resource
        import signal as _signal
        _signal.signal(_signal.SIGXFSZ, _signal.SIG_IGN)   # EFBIG instead of death
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


#: disk_full's segment length (wall time) on its tmpfs
SEGMENT_S = 0.3


def disk_full(quick: bool, workdir: Path) -> Result:
    """Fill the disk under the recorder mid-run (a 384 KiB tmpfs, else RLIMIT_FSIZE)."""
    mnt = Path(workdir) / 'full'
    mounted = _tmpfs(mnt, '384k')
    bag = mnt / 'run.mcap'
    how = ('a 384 KiB tmpfs' if mounted else
           'RLIMIT_FSIZE 384 KiB on the recorder process (no tmpfs: not root)')
    try:
        with Graph('sim') as g:
            seq = _Sequence(g)
            g.start_process('mcap_recorder', overrides={
                # segments rotate by wall time: 0.3 s lets several finish before the disk
                # fills (with 1 s, a fast twin filled 384 KiB inside the first one: nothing
                # finished to check, a third of the runs on this machine)
                'output': str(bag), 'max_duration': SEGMENT_S if mounted else 0.0,
                'flush_period': 0.5, 'topics': _recorder_topics()},
                preexec_fn=None if mounted else _fsize_limit(384 << 10))
            check(g.wait(lambda: g.observer.count_subscribers('/imu/data') >= 6, 60),
                  'the recorder did not subscribe')
            check(g.wait(seq.matched, 30), f'the recorder did not subscribe {SEQUENCE_TOPIC}')
            t_wall = time.monotonic_ns()
            full = []

            def errored():
                full[:] = [(t, m, v) for t, lv, m, v in
                           g.observer.statuses('mcap_recorder', t_wall)
                           if int(v.get('dropped_write_error', '0') or 0) > 0]
                return bool(full)
            check(g.wait(errored, 120), 'the disk never filled (no dropped_write_error)')
            full_at = g.sim_time_ns()
            g.run_sim(2.0)
            last = g.observer.statuses('mcap_recorder', t_wall)[-1]
            g.kill('mcap_recorder', sig=2)                 # SIGINT: finish what it can
            seq.stop()
            done, part = _segments(bag)
            complete = set()
            sequence = []
            for p in done:
                complete |= _mcap_imu_stamps(p)
                sequence += _mcap_sequence(p)
            # the recorder's own loss before the disk filled: none (see _Sequence)
            gaps = _sequence_gaps(sequence)
            check(not gaps, f'{SEQUENCE_TOPIC} (reliable) has gaps inside the finished '
                  f'segments: {gaps}')
            check(complete, f'no finished segment with /imu/data before the disk filled '
                  f'({len(done)} finished, {len(part)} open)')
            seen = _observed_imu(g, min(complete), max(complete))
            inside = seen - complete        # best-effort QoS: the middleware's, in transit
            check(len(inside) <= 0.5 * len(seen), f'{len(inside)} IMU samples missing '
                  f'inside the finished segments ({_runs_ms(inside, min(complete))} ms)')
    finally:
        if mounted:
            subprocess.run(['umount', '-l', str(mnt)], capture_output=True, timeout=10)
    dropped = int(last[3].get('dropped_write_error', '0') or 0)
    level = {0: 'OK', 1: 'WARN', 2: 'ERROR'}.get(last[1], last[1])
    check(dropped > 0, 'no write error counted')
    return Result('disk_full', 'disk full under the recorder',
                  how + (f', {SEGMENT_S:g} s segments' if mounted else ''),
                  f'{level} `{last[2].replace(str(mnt), "<bag dir>")[:80]}` on /diagnostics; '
                  '`dropped_write_error` counts '
                  'every message from then on',
                  f'the robot is unaffected; {len(done)} finished segment(s) intact (read by '
                  'the `mcap` library), the failing one left as `.part`; retry every 5 s',
                  f'{dropped} messages counted as dropped (`dropped_write_error`) in the '
                  f'{(g.sim_time_ns() - full_at) * 1e-9:.0f} s after the disk filled; '
                  f'none of {len(sequence)} messages of a reliable 200 Hz counter and '
                  f'{len(inside)} of {len(seen)} IMU samples (best-effort QoS, in transit) '
                  'missing inside the finished segments',
                  {'segments': len(done), 'dropped_write_error': dropped, 'tmpfs': mounted,
                   'lost_in_transit': len(inside), 'sequence_recorded': len(sequence)})


CASES.update({'recorder_sigkill': recorder_sigkill, 'disk_full': disk_full})

#: holes found by these cases in code this suite does not own: case -> (the text of its
#: failure, what would close it); docs/RELIABILITY.md prints them under "Not met"
HOLES: Dict[str, tuple] = {
}


def run_case(name: str, quick: bool, workdir: Path) -> Result:
    """Run one case; a failed claim or a crash becomes a failed :class:`Result`."""
    try:
        return CASES[name](quick, workdir)
    except Exception as exc:  # noqa: BLE001 - the report shows every failure
        doc = (CASES[name].__doc__ or name).strip().splitlines()[0]
        return Result(name, doc, '', '', '', '', passed=False,
                      error=f'{type(exc).__name__}: {exc}')
