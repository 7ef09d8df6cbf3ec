"""
Joint transforms of a URDF, as robot_state_publisher computes them (no KDL, no numpy).

A URDF joint places its child link in its parent link's frame: first the joint origin
(``xyz``, then fixed-axis ``rpy``: R = Rz(yaw) Ry(pitch) Rx(roll)), then the joint motion
about / along the unit ``axis`` given in the joint frame: a rotation by the position q (rad)
for ``revolute`` and ``continuous``, a translation by q (m) for ``prismatic``. So the
parent -> child transform of a moving joint is ``T(xyz) R(rpy) R(axis, q)`` (revolute) or
``T(xyz) R(rpy) T(q axis)`` (prismatic); a ``fixed`` joint is ``T(xyz) R(rpy)``.

Transforms are tuples ``(parent, child, (x, y, z), (qx, qy, qz, qw))``: translation in m in
the parent frame, rotation as a unit quaternion (x, y, z, w) taking child-frame vectors to
the parent frame, as in ``geometry_msgs/TransformStamped``. Plain floats throughout: this
runs once per ``/joint_states`` message (200 Hz) and must stay cheap.
"""
from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence, Tuple
import xml.etree.ElementTree as ElementTree

Vec3 = Tuple[float, float, float]
Quat = Tuple[float, float, float, float]
Transform = Tuple[str, str, Vec3, Quat]

MOVING_TYPES = ('revolute', 'continuous', 'prismatic')
JOINT_TYPES = MOVING_TYPES + ('fixed',)


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: type, link names, origin (m, rad) and unit axis in the joint frame."""

    name: str
    kind: str
    parent: str
    child: str
    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)
    axis: Vec3 = (1.0, 0.0, 0.0)


def _floats(text: Optional[str], default: Vec3, what: str) -> Vec3:
    if text is None:
        return default
    parts = text.split()
    try:
        values = tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f'{what}: expected 3 numbers, got {text!r}') from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ValueError(f'{what}: expected 3 finite numbers, got {text!r}')
    return values


def parse_urdf(text: str) -> Tuple[str, List[UrdfJoint]]:
    """
    Parse the joints of a URDF document.

    :param text: the URDF XML.
    :returns: ``(root link, joints in document order)``.
    :raises ValueError: malformed XML, a missing attribute, a non-finite number, a joint
        type other than revolute / continuous / prismatic / fixed, a zero axis, or a link
        tree that is not a tree with one root.
    """
    try:
        root = ElementTree.fromstring(text)
    except ElementTree.ParseError as exc:
        raise ValueError(f'URDF is not well-formed XML: {exc}') from None
    if root.tag != 'robot':
        raise ValueError(f'URDF root element is <{root.tag}>, expected <robot>')
    links = [link.get('name') for link in root.findall('link')]
    if not links or any(not name for name in links):
        raise ValueError('URDF has no links or a link without a name')
    joints: List[UrdfJoint] = []
    for el in root.findall('joint'):
        name, kind = el.get('name'), el.get('type')
        if not name:
            raise ValueError('URDF joint without a name')
        if kind not in JOINT_TYPES:
            raise ValueError(f'joint {name}: type {kind!r} not supported '
                             f'(one of {", ".join(JOINT_TYPES)})')
        parent, child = el.find('parent'), el.find('child')
        if parent is None or child is None or not parent.get('link') or not child.get('link'):
            raise ValueError(f'joint {name}: needs <parent link=...> and <child link=...>')
        origin = el.find('origin')
        xyz = _floats(origin.get('xyz') if origin is not None else None, (0.0, 0.0, 0.0),
                      f'joint {name} origin xyz')
        rpy = _floats(origin.get('rpy') if origin is not None else None, (0.0, 0.0, 0.0),
                      f'joint {name} origin rpy')
        axis_el = el.find('axis')
        axis = _floats(axis_el.get('xyz') if axis_el is not None else None, (1.0, 0.0, 0.0),
                       f'joint {name} axis')
        norm = math.sqrt(sum(a * a for a in axis))
        if kind in MOVING_TYPES and norm < 1e-12:
            raise ValueError(f'joint {name}: zero axis')
        if norm >= 1e-12:
            axis = (axis[0] / norm, axis[1] / norm, axis[2] / norm)
        joints.append(UrdfJoint(name, kind, parent.get('link'), child.get('link'), xyz, rpy,
                                axis))
    children = [j.child for j in joints]
    if len(set(children)) != len(children):
        raise ValueError('URDF link with two parent joints')
    unknown = {j.parent for j in joints} | set(children)
    unknown -= set(links)
    if unknown:
        raise ValueError(f'URDF joints name undefined links: {", ".join(sorted(unknown))}')
    roots = [name for name in links if name not in set(children)]
    if len(roots) != 1:
        raise ValueError(f'URDF must have exactly one root link, has {roots}')
    return roots[0], joints


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def rpy_quat(roll: float, pitch: float, yaw: float) -> Quat:
    """Quaternion (x, y, z, w) of URDF fixed-axis rpy: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate vector ``v`` by unit quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    return (v[0] + w * tx + (y * tz - z * ty),
            v[1] + w * ty + (z * tx - x * tz),
            v[2] + w * tz + (x * ty - y * tx))


class JointTransforms:
    """
    Parent -> child transforms of a URDF's joints from joint positions.

    Precomputes each joint's origin rotation, so one moving joint costs a sin, a cos and a
    quaternion product per update.

    :param urdf: the URDF XML text.
    :raises ValueError: see :func:`parse_urdf`.
    """

    def __init__(self, urdf: str):
        self.root, joints = parse_urdf(urdf)
        self.joints = joints
        self.moving = [j for j in joints if j.kind in MOVING_TYPES]
        self.fixed = [j for j in joints if j.kind == 'fixed']
        #: names of the moving joints, in URDF order
        self.moving_names = tuple(j.name for j in self.moving)
        self._index = {name: i for i, name in enumerate(self.moving_names)}
        #: per moving joint: (prismatic, origin xyz, origin rotation, axis, axis in parent)
        self.precomputed = []
        for j in self.moving:
            q0 = rpy_quat(*j.rpy)
            self.precomputed.append((j.kind == 'prismatic', j.xyz, q0, j.axis, rotate(q0, j.axis)))

    def fixed_transforms(self) -> List[Transform]:
        """Return the transforms of the fixed joints (they never change)."""
        return [(j.parent, j.child, j.xyz, rpy_quat(*j.rpy)) for j in self.fixed]

    def select(self, names: Sequence[str]) -> Tuple[Tuple[int, int], ...]:
        """
        Match a JointState's names to the moving joints.

        :returns: ``((moving joint index, index in names), ...)`` for every moving joint
            that ``names`` contains, in URDF order (names the URDF lacks are ignored, as
            robot_state_publisher ignores them).
        """
        pos = {name: k for k, name in enumerate(names)}
        return tuple((i, pos[name]) for i, name in enumerate(self.moving_names)
                     if name in pos)

    def joint_transform(self, i: int, q: float) -> Tuple[Vec3, Quat]:
        """Return translation (m) and rotation (x, y, z, w) of moving joint ``i`` at ``q``."""
        prismatic, xyz, q0, axis, axis_parent = self.precomputed[i]
        if prismatic:
            return ((xyz[0] + axis_parent[0] * q, xyz[1] + axis_parent[1] * q,
                     xyz[2] + axis_parent[2] * q), q0)
        s, c = math.sin(0.5 * q), math.cos(0.5 * q)
        return xyz, quat_multiply(q0, (axis[0] * s, axis[1] * s, axis[2] * s, c))

    def moving_transforms(self, selection: Sequence[Tuple[int, int]],
                          positions: Sequence[float]) -> List[Transform]:
        """
        Return the transforms of the selected moving joints.

        :param selection: from :meth:`select` for the names ``positions`` follows.
        :param positions: joint positions (rad or m) in the JointState's order.
        :raises ValueError: a selected position is missing or not finite.
        """
        out = []
        for i, k in selection:
            try:
                q = float(positions[k])
            except IndexError:
                raise ValueError(f'no position for joint {self.moving_names[i]}') from None
            if not math.isfinite(q):
                raise ValueError(f'non-finite position {q} for joint {self.moving_names[i]}')
            j = self.moving[i]
            t, r = self.joint_transform(i, q)
            out.append((j.parent, j.child, t, r))
        return out

    def link_poses(self, positions: Dict[str, float]) -> Dict[str, Tuple[Vec3, Quat]]:
        """
        Pose of every link in the root frame (forward kinematics; for tests and tools).

        :param positions: joint name -> position; missing moving joints count as 0.
        :returns: link -> (translation, rotation) in the root link's frame.
        """
        poses: Dict[str, Tuple[Vec3, Quat]] = {self.root: ((0.0, 0.0, 0.0),
                                                           (0.0, 0.0, 0.0, 1.0))}
        pending = list(self.joints)
        while pending:
            rest = []
            for j in pending:
                if j.parent not in poses:
                    rest.append(j)
                    continue
                if j.kind == 'fixed':
                    t, r = j.xyz, rpy_quat(*j.rpy)
                else:
                    t, r = self.joint_transform(self._index[j.name],
                                                float(positions.get(j.name, 0.0)))
                pt, pr = poses[j.parent]
                d = rotate(pr, t)
                poses[j.child] = ((pt[0] + d[0], pt[1] + d[1], pt[2] + d[2]),
                                  quat_multiply(pr, r))
            if len(rest) == len(pending):
                raise ValueError('URDF joints do not connect to the root link')
            pending = rest
        return poses
