"""
Foot position <-> joint angles for the 3-DOF legs (HAA about x, HFE about y, KFE about y).

Conventions (see ``core/legs.py``): foot positions are foot-sphere centres in base_link
(m), shape (4, 3); joint angles are (4, 3) in rad, columns HAA, HFE, KFE, right-hand
rotations about base_link axes at zero pose (leg straight down).

With hip-relative foot ``p = (x, y, z)`` and the leg plane rotated by ``q0`` about x::

    x  = -l1 sin(q1) - l2 sin(q1 + q2)
    z' = -l1 cos(q1) - l2 cos(q1 + q2)        (in the leg plane, negative = down)
    y  = -sin(q0) z',   z = cos(q0) z'

Positive HAA swings the foot to +y (left). Fore and hind knees are mirrored: the knee angle
is ``q2 = knee_sign * bend`` with ``bend >= 0``; fore knees (sign -1) and hind knees
(sign +1) both point toward the body centre.
"""
from dataclasses import dataclass
import math

import numpy as np

from .legs import as_leg_array, JOINT_TYPES
from .robot import RobotConfig


@dataclass(frozen=True)
class IKResult:
    """
    Inverse kinematics output.

    ``q`` (4, 3) joint angles in rad; ``reached`` (4, 3) foot positions actually reached
    (base_link, m) after clamping; ``clamped`` (4,) bool, True where the target was outside
    the reachable set or the joint limits and was moved to the nearest reachable point.
    """

    q: np.ndarray
    reached: np.ndarray
    clamped: np.ndarray


class LegKinematics:
    """Forward and inverse kinematics for the four legs of one robot geometry."""

    def __init__(self, robot: RobotConfig):
        self.robot = robot
        self.l1 = robot.thigh_length
        self.l2 = robot.shank_length
        self.hips = robot.hips
        self.knee_signs = robot.knee_signs
        # Reach limits with a small margin so the knee never locks straight or folds flat.
        lim = robot.joint_limits['KFE']
        self.bend_min, self.bend_max = lim
        self.r_max = self._reach(self.bend_min)
        self.r_min = self._reach(self.bend_max)
        self.q_low = np.array([[robot.joint_limits[j][0] for j in JOINT_TYPES]] * 4)
        self.q_high = np.array([[robot.joint_limits[j][1] for j in JOINT_TYPES]] * 4)
        # Knee limits are on the bend magnitude: convert per leg to signed limits.
        for i, s in enumerate(self.knee_signs):
            lo, hi = sorted((s * lim[0], s * lim[1]))
            self.q_low[i, 2], self.q_high[i, 2] = lo, hi
        self._hips = self.hips.tolist()
        self._knee_signs = [float(v) for v in self.knee_signs]
        self._q_low, self._q_high = self.q_low.tolist(), self.q_high.tolist()

    def _reach(self, bend: float) -> float:
        return float(np.sqrt(self.l1 ** 2 + self.l2 ** 2 + 2 * self.l1 * self.l2 * np.cos(bend)))

    def forward(self, q) -> np.ndarray:
        """
        Foot positions for joint angles.

        :param q: (4, 3) joint angles in rad (HAA, HFE, KFE per leg).
        :returns: (4, 3) foot-sphere centres in base_link, m.
        """
        q = as_leg_array(q, 'joint angles')
        return np.array(self._forward_rows(q.tolist()))

    def _forward_rows(self, q):
        # Plain floats per leg: on (4,) arrays numpy's per-call overhead is most of the cost
        # (measured: the IK went from 50 to 20 us per call, docs/PERFORMANCE.md).
        l1, l2 = self.l1, self.l2
        out = []
        for (q0, q1, q2), (hx, hy, hz) in zip(q, self._hips):
            x = -l1 * math.sin(q1) - l2 * math.sin(q1 + q2)
            zp = -l1 * math.cos(q1) - l2 * math.cos(q1 + q2)
            out.append([hx + x, hy - math.sin(q0) * zp, hz + math.cos(q0) * zp])
        return out

    def inverse(self, feet) -> IKResult:
        """
        Joint angles for foot positions; unreachable targets are clamped, never NaN.

        :param feet: (4, 3) foot-sphere centres in base_link, m.
        :returns: :class:`IKResult` with angles, reached positions and a clamp flag per leg.
        :raises ValueError: on a wrong shape or non-finite input.
        """
        feet = as_leg_array(feet, 'foot positions')
        l1, l2 = self.l1, self.l2
        r_min, r_max = self.r_min, self.r_max
        qs, clamped = [], []
        for i, ((fx, fy, fz), (hx, hy, hz)) in enumerate(zip(feet.tolist(), self._hips)):
            x, y, z0 = fx - hx, fy - hy, fz - hz
            # The foot must be below the hip for the leg plane to be defined.
            clamp = z0 > -1e-3
            z = -1e-3 if clamp else z0
            q0 = math.atan2(y, -z)
            zp = -math.hypot(y, z)
            r = math.hypot(x, zp)
            r_c = min(max(r, r_min), r_max)
            clamp |= abs(r_c - r) > 1e-9
            scale = r_c / max(r, 1e-12) if r > 1e-12 else 1.0
            x, zp = x * scale, zp * scale
            cos_b = (r_c * r_c - l1 * l1 - l2 * l2) / (2 * l1 * l2)
            bend = math.acos(min(max(cos_b, -1.0), 1.0))
            q2 = self._knee_signs[i] * bend
            alpha = math.atan2(-x, -zp)
            q1 = alpha - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
            row = []
            for j, v in enumerate((q0, q1, q2)):
                c = min(max(v, self._q_low[i][j]), self._q_high[i][j])
                clamp |= abs(c - v) > 1e-9
                row.append(c)
            qs.append(row)
            clamped.append(clamp)
        return IKResult(q=np.array(qs), reached=np.array(self._forward_rows(qs)),
                        clamped=np.array(clamped, dtype=bool))
