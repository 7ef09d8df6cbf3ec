"""
A passive observer of the running graph for ``trampoline run``: status line and summary.

Subscribes ``/imu/data``, ``/foot_contacts`` and ``/diagnostics``; keeps the attitude and
contact time series (aligned by stamp) and the latest diagnostics values per status name.
"""
import math
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, QoSReliabilityPolicy
from sensor_msgs.msg import Imu, JointState

from .conversions import contacts_tick, imu_tick
from .qos import DIAGNOSTICS, FOOT_CONTACTS, IMU, RELIABLE
from ..core.attitude import quat_to_rpy, quats_to_rpy
from ..recording.timeseries import hold_contacts


class RunMonitor(Node):
    """Collects what the summary and the live status need, and nothing else."""

    def __init__(self, **kwargs):
        super().__init__('trampoline_run_monitor', **kwargs)
        #: (stamp_ns, qx, qy, qz, qw) per IMU sample: angles are made for the summary, all at
        #: once (quats_to_rpy), not one by one at 200 Hz
        self.imu: List[tuple] = []
        self.contacts: Dict[int, np.ndarray] = {}
        self.latest_contacts = np.zeros(4, dtype=bool)
        self.diag: Dict[str, Dict[str, str]] = {}
        #: statuses received per node name (``<node>: <task>`` -> node)
        self.diag_counts: Dict[str, int] = {}
        #: False once the run's time is over: diagnostics still come in, samples no more
        self.sampling = True
        self._wall0 = time.monotonic()
        self._rate_mark = (time.monotonic(), 0)
        # Best effort like the publishers, but deep: the observer must not drop samples when
        # its process is busy printing or polling children.
        deep = QoSProfile(depth=2000, reliability=QoSReliabilityPolicy.BEST_EFFORT)
        self.create_subscription(Imu, IMU, self._on_imu, deep, raw=True)
        self.create_subscription(JointState, FOOT_CONTACTS, self._on_contacts, deep, raw=True)
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diag, RELIABLE)

    def _on_imu(self, buf: bytes) -> None:
        if not self.sampling:
            return
        try:
            t = imu_tick(buf)            # decoded once for the nodes of this process
        except ValueError:
            return
        self.imu.append((t.stamp_ns, *t.quat))

    def _on_contacts(self, buf: bytes) -> None:
        if not self.sampling:
            return
        try:
            stamp_ns, c = contacts_tick(buf)
        except ValueError:
            return
        self.latest_contacts = c
        self.contacts[stamp_ns] = c

    def _on_diag(self, msg: DiagnosticArray) -> None:
        for s in msg.status:
            node = s.name.split(':')[0]
            self.diag_counts[node] = self.diag_counts.get(node, 0) + 1
            self.diag[s.name] = {kv.key: kv.value for kv in s.values}
            self.diag[s.name]['_level'] = str(s.level[0] if isinstance(s.level, bytes)
                                              else s.level)
            self.diag[s.name]['_message'] = s.message

    def diag_value(self, node: str, key: str) -> Optional[str]:
        """Latest diagnostics value ``key`` published by node ``node`` (any task)."""
        for name, values in self.diag.items():
            if name.split(':')[0] == node and key in values:
                return values[key]
        return None

    @property
    def last_pitch(self) -> float:
        if not self.imu:
            return math.nan
        try:
            return quat_to_rpy(self.imu[-1][1:])[1]
        except ValueError:
            return math.nan

    def tick_rate(self) -> float:
        """IMU samples per wall second since the previous call."""
        now, n = time.monotonic(), len(self.imu)
        t0, n0 = self._rate_mark
        self._rate_mark = (now, n)
        return (n - n0) / max(now - t0, 1e-6)

    def series(self):
        """
        Return (t (N,), contacts (N, 4), rpy (N, 3)) of the IMU samples seen so far.

        Contacts are those in force at each sample (the latest stamped at or before it),
        as the generators see them; t starts at the first sample.
        """
        if not self.imu:
            return np.zeros(0), np.zeros((0, 4), dtype=bool), np.zeros((0, 3))
        rows = sorted(self.imu)
        stamps = np.array([r[0] for r in rows], dtype=np.int64)
        keep = np.concatenate(([True], np.diff(stamps) > 0))
        stamps = stamps[keep]
        rpy = quats_to_rpy(np.array([r[1:] for r in rows], dtype=float)[keep])
        ct = np.array(sorted(self.contacts), dtype=np.int64)
        cv = np.array([self.contacts[k] for k in ct], dtype=bool).reshape(-1, 4)
        held = hold_contacts(stamps, ct, cv)
        return (stamps - stamps[0]) * 1e-9, held, rpy
