"""
Executor and main() plumbing shared by every node.

The PyPI Jazzy wheels' ``EventsExecutor.spin()`` runs no callback and ignores SIGINT. Its
``spin_once`` works but costs about 30 us of CPU even when nothing is ready (measured: a
loop of ``spin_once(0)`` calls was a fifth of a hardware run's main thread), while
``spin_until_future_complete(future)`` runs every callback as it comes inside the C++
loop. :class:`Spinner` runs it in slices; every node and ``trampoline run`` spin through
it (:func:`spin_nodes`), checking their stop conditions between slices.
"""
import faulthandler
import gc
import os
import signal
import sys
import threading
from typing import Callable, Iterable, Optional

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidHandle, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from . import diagnostics

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # pragma: no cover - older rclpy without the C++ events executor
    EventsExecutor = None


def make_executor(context=None, kind: str = 'events'):
    """Make an executor of ``kind`` ('events' or 'single') bound to ``context``."""
    if kind == 'events' and EventsExecutor is not None:
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


class Spinner:
    """
    Spin an executor in slices of ``slice_s`` (steady clock), also while it is never idle.

    The events executor's ``spin_until_future_complete`` returns at its timeout only when
    it is idle: in the lockstep twin there is always work, so a steady-clock timer on
    ``node`` completes each slice's future instead. A fresh future each slice: the
    executor adds a done-callback to it, so a shared one would collect them forever.
    """

    def __init__(self, executor, node, slice_s: float = 0.05):
        self.executor = executor
        self.slice_s = float(slice_s)
        self._node = node
        self._future: Optional[Future] = None
        self._timer = node.create_timer(self.slice_s, self._end_slice,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def _end_slice(self) -> None:
        future = self._future
        if future is not None and not future.done():
            future.set_result(True)

    def spin(self) -> None:
        """Run callbacks as they become ready for about one slice."""
        self._future = Future()
        self.executor.spin_until_future_complete(self._future, timeout_sec=2 * self.slice_s)

    def close(self) -> None:
        """Remove the slice timer (idempotent)."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None


def spin_nodes(nodes: Iterable, context=None, stop: Optional[threading.Event] = None,
               until: Optional[Callable[[], bool]] = None, kind: str = 'events',
               timeout_sec: float = 0.05) -> None:
    """
    Spin ``nodes`` on one executor until shutdown, ``stop`` is set or ``until()`` is true.

    :param timeout_sec: length of one spin slice: bounds the reaction time to ``stop``.
    """
    executor = make_executor(context, kind)
    nodes = list(nodes)
    for node in nodes:
        executor.add_node(node)
    spinner = Spinner(executor, nodes[0], timeout_sec)
    try:
        ctx = context or rclpy.get_default_context()
        while ctx.ok():
            if stop is not None and stop.is_set():
                break
            if until is not None and until():
                break
            spinner.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # The events executor raises a bare RuntimeError when SIGINT shuts the context
        # down under it; anything else is a real error.
        ctx = context or rclpy.get_default_context()
        if ctx.ok():
            raise
    finally:
        spinner.close()
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown()


def take_queued(sub, limit: int):
    """
    Yield ``(msg, info)`` for each message queued on subscription ``sub``, at most ``limit``.

    What the middleware has received and the executor not yet delivered; the executor
    later finds the queue empty and runs nothing twice. Stops at a destroyed handle or a
    shut-down context (nothing left to take).
    """
    for _ in range(limit):
        try:
            with sub.handle:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
        except (InvalidHandle, RuntimeError):
            return
        if taken is None:
            return
        yield taken


def freeze_startup_objects() -> None:
    """
    Collect once, then move every object alive after start-up out of the collector's reach.

    A full (generation 2) collection walks every tracked object: with rclpy, numpy and
    pybullet loaded that took 35 ms in a hardware run, longer than the mux's 30 ms stale
    limit, and latched the safe stance. Objects made while building the nodes live as long
    as the process; ``gc.freeze()`` (Python 3.7+) keeps later collections to what the
    control loop itself allocates.
    """
    gc.collect()
    gc.freeze()


def run_node(factory: Callable, args=None) -> int:
    """
    Run a one-node executable (the body of ``main()``): init, build, spin, clean up.

    SIGINT and SIGTERM end it cleanly (exit code 0). A ValueError while building the
    node (a bad parameter, a malformed config file) is printed as one line, exit code 2.
    ``--rt-priority N`` and ``--cpus LIST`` before ``--ros-args`` ask for real-time
    scheduling (:mod:`.realtime`) before rclpy starts its threads.
    """
    from . import dds_profile, realtime
    try:
        args, priority, cpus = realtime.pop_args(sys.argv if args is None else args)
    except ValueError as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    if not dds_profile.apply_or_report(os.path.basename(sys.argv[0] or 'node')):
        return 2
    realtime.apply_and_report(priority, cpus)
    # Our own SIGINT/SIGTERM handlers stop the spin loop; the context is shut down only
    # after the node is destroyed (rclpy's handler would shut it down under the executor).
    stop = threading.Event()

    def _term(signum, frame):
        stop.set()

    signal.signal(signal.SIGTERM, _term)
    signal.signal(signal.SIGINT, _term)
    if hasattr(signal, 'SIGUSR1'):
        # `kill -USR1 PID` prints every thread's Python stack to stderr: what a node that
        # does not stop is waiting for (the executables test asks for it on a timeout)
        faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = factory()
        freeze_startup_objects()
        spin_nodes([node], stop=stop)
    except KeyboardInterrupt:
        pass
    except (ValueError, FileNotFoundError, ParameterException) as exc:
        # A bad parameter (type, range, choice) or config file: one line, no traceback.
        print(f'error: {exc}', file=sys.stderr)
        return 2
    finally:
        if node is not None:
            if rclpy.ok():
                diagnostics.publish_final([node])   # its last counters, for a recorder
            close = getattr(node, 'close', None)
            if close is not None:
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def share_sim_clock(nodes: Iterable) -> int:
    """
    Drive the clocks of all sim-time ``nodes`` of one process from a single /clock.

    Each node with ``use_sim_time`` subscribes ``/clock`` itself: seven subscriptions, so
    seven deliveries and Python callbacks per 5 ms tick in ``trampoline run --mode sim``.
    Here the first such node keeps its subscription and the others' clocks are attached to
    its time source instead (their own time sources drop their subscriptions). Timers and
    ``now()`` behave as before. Only for nodes that live and die together (one
    ``trampoline run`` process). Returns how many clocks were moved.
    """
    sim = [n for n in nodes if n.has_parameter('use_sim_time')
           and n.get_parameter('use_sim_time').value
           and getattr(n, '_time_source', None) is not None]
    if len(sim) < 2:
        return 0
    owner = sim[0]._time_source
    for node in sim[1:]:
        node._time_source.detach_node()
        owner.attach_clock(node.get_clock())
    return len(sim) - 1
