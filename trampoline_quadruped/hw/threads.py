"""
Give the calling Python thread its name in the kernel too.

Python 3.11 names threads only for itself: ``top -H``, ``ps -L`` and
``/proc/PID/task/TID/comm`` show every thread of a node as ``python``. The drivers', the
simulators' and the recorder's threads call :func:`name_os_thread` first thing, so that a
user (and ``tools/thread_cpu.py``) sees which of them uses the CPU: ``imu-rx``,
``foot_switch-rx``, ``servo_bus-bus``, ``servo_bus-rx``, ``mcap_writer``, ``sim-imu``.
Linux only (``prctl(PR_SET_NAME)``, 15 bytes); elsewhere it does nothing. No ROS here.
"""
import ctypes
import os
import signal
import sys
import threading
from typing import Optional

_PR_SET_PDEATHSIG = 1
_PR_SET_NAME = 15
#: the kernel keeps 15 bytes of a thread's name (16 with the terminating zero)
OS_NAME_BYTES = 15
_prctl = None
_lock = threading.Lock()


def _load_prctl():
    global _prctl
    with _lock:                 # threads start together: the first one loads libc
        if _prctl is None:
            _prctl = False
            if sys.platform.startswith('linux'):
                try:
                    # the process's own symbols: libc is loaded (no ldconfig subprocess)
                    _prctl = ctypes.CDLL(None, use_errno=True).prctl
                except (OSError, AttributeError):
                    pass
        return _prctl


def os_thread_name(name: str) -> str:
    """
    Return the name the kernel keeps for a thread called ``name``.

    A ``_driver`` before the ``-suffix`` is dropped (``servo_bus_driver-bus`` and
    ``servo_bus_driver-rx`` would both be ``servo_bus_drive``), then the first 15 bytes
    kept.
    """
    raw = name.replace('_driver-', '-').encode('utf-8', 'replace')[:OS_NAME_BYTES]
    return raw.decode('utf-8', 'ignore')


def name_os_thread(name: Optional[str] = None) -> bool:
    """
    Name the calling thread in the kernel: ``name`` or its Python name (:func:`os_thread_name`).

    :returns: True if the kernel took it; False where it cannot (not Linux, no libc).
    """
    try:                        # a name is a convenience: never fail the thread over it
        prctl = _load_prctl()
        if not prctl:
            return False
        raw = os_thread_name(threading.current_thread().name if name is None else name)
        return prctl(_PR_SET_NAME, ctypes.c_char_p(raw.encode('utf-8')), 0, 0, 0) == 0
    except Exception:  # noqa: BLE001
        return False


def die_with_parent(parent_pid: int, sig: int = signal.SIGKILL) -> bool:
    """
    Ask the kernel to send ``sig`` to this process when its parent ``parent_pid`` dies.

    For a forked helper process (the bench's probes) that must not outlive its parent.
    When the parent is already gone, exits at once (status 1). Linux only
    (``prctl(PR_SET_PDEATHSIG)``).

    :returns: True if the kernel took the request; False where it cannot.
    """
    prctl = _load_prctl()
    ok = bool(prctl) and prctl(_PR_SET_PDEATHSIG, int(sig), 0, 0, 0) == 0
    if os.getppid() != parent_pid:          # it died before the request took effect
        os._exit(1)
    return ok
