"""Robot geometry from ``config/robot.yaml``: the numbers kinematics, drivers and twin share.

Also resolves the package's config directory the same way in a source tree, a venv
(``pip install``) and a colcon install (``share/trampoline_quadruped/config``).
"""
from dataclasses import dataclass, field
import os
from pathlib import Path
import sys
from typing import Dict, Optional, Tuple

import numpy as np
import yaml

from .legs import FORE_SIGN, JOINT_NAMES, LEFT_SIGN
from .yaml_fields import number, section

PACKAGE = 'trampoline_quadruped'


def config_dir(marker: str = 'robot.yaml') -> Path:
    """
    Directory holding the shipped config files: the first of these with ``marker`` in it.

    Order: ``$TRAMPOLINE_CONFIG_DIR``, the source tree next to the package (editable
    installs and checkouts), the ament index (colcon installs, ``AMENT_PREFIX_PATH``), then
    ``<sys.prefix>/share/trampoline_quadruped/config`` (``pip install`` into a venv).
    """
    env = os.environ.get('TRAMPOLINE_CONFIG_DIR')
    candidates = [Path(env)] if env else []
    candidates.append(Path(__file__).resolve().parents[2] / 'config')
    try:
        from ament_index_python.packages import get_package_share_directory
        candidates.append(Path(get_package_share_directory(PACKAGE)) / 'config')
    except Exception:  # noqa: BLE001 - no ament index, or the package is not indexed
        pass
    candidates.append(Path(sys.prefix) / 'share' / PACKAGE / 'config')
    for cand in candidates:
        if (cand / marker).is_file():
            return cand
    raise FileNotFoundError(
        f'cannot find the trampoline_quadruped config directory ({marker}); looked in '
        + ', '.join(str(c) for c in candidates) + '; set TRAMPOLINE_CONFIG_DIR')


def config_path(name: str) -> Path:
    """Path of a shipped config file such as ``'hopping.yaml'``."""
    return config_dir() / name


@dataclass(frozen=True)
class ServoCalibration:
    """One servo: joint angle q (rad) -> ticks = center + direction * tpr * (q - zero)."""

    joint: str
    servo_id: int
    zero_offset: float
    direction: int
    ticks_per_rad: float
    center: int


@dataclass(frozen=True)
class RobotConfig:
    """
    Robot geometry (SI units, base_link frame).

    ``hips`` is (4, 3): the hip point of each leg in base_link. ``nominal_stance`` is (4, 3):
    the stretched stance foot positions (foot sphere centres) the gait starts from.
    """

    body_size: Tuple[float, float, float] = (0.45, 0.18, 0.07)
    body_mass: float = 3.3
    leg_mass: float = 0.30
    thigh_length: float = 0.11
    shank_length: float = 0.11
    foot_radius: float = 0.0075
    hip_x: float = 0.225
    hip_y: float = 0.10
    hip_z: float = 0.0
    knee_sign_fore: int = -1
    knee_sign_hind: int = 1
    stance_depth: float = 0.1875
    ws_z_down: float = 0.0125
    ws_z_up: float = 0.0425
    ws_x_half: float = 0.05
    ws_y_half: float = 0.04
    joint_limits: Dict[str, Tuple[float, float]] = field(default_factory=lambda: {
        'HAA': (-0.6, 0.6), 'HFE': (-1.6, 1.6), 'KFE': (0.05, 2.7)})
    servo_max_torque: float = 5.0
    servo_max_speed: float = 6.0
    servo_protocol: str = 'dynamixel2'
    servos: Tuple[ServoCalibration, ...] = ()
    source: Optional[str] = None

    def __post_init__(self):
        positive = ('body_mass', 'leg_mass', 'thigh_length', 'shank_length', 'foot_radius',
                    'hip_x', 'hip_y', 'stance_depth', 'ws_z_down', 'ws_z_up', 'ws_x_half',
                    'ws_y_half', 'servo_max_torque', 'servo_max_speed')
        for name in positive:
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f'{self._where()}robot.{name}: must be a positive number, '
                                 f'got {value!r}')
        for name in ('knee_sign_fore', 'knee_sign_hind'):
            if getattr(self, name) not in (-1, 1):
                raise ValueError(f'{self._where()}robot.knee_sign: must be -1 or 1')
        if self.knee_sign_fore == self.knee_sign_hind:
            raise ValueError(f'{self._where()}robot.knee_sign: fore and hind knees must be '
                             'mirrored (opposite signs), or the hip reactions flip the body')
        reach = self.thigh_length + self.shank_length
        deepest = self.stance_depth + self.ws_z_down
        if deepest >= reach:
            raise ValueError(f'{self._where()}robot: stance_depth + workspace.z_down = '
                             f'{deepest:.4f} m is not reachable by legs of {reach:.4f} m')
        if self.stance_depth - self.ws_z_up <= abs(self.thigh_length - self.shank_length):
            raise ValueError(f'{self._where()}robot: the contracted stance is too short')

    def _where(self) -> str:
        return f'{self.source}: ' if self.source else ''

    @property
    def mass_total(self) -> float:
        """Total mass in kg (body + 4 legs)."""
        return self.body_mass + 4 * self.leg_mass

    def _derived(self, name: str, make) -> np.ndarray:
        # The config is frozen, so derived arrays are computed once; callers get a copy
        # (the control loop reads these every tick: np.stack was 8 us a call).
        cache = self.__dict__.setdefault('_derived_cache', {})
        arr = cache.get(name)
        if arr is None:
            arr = cache[name] = make()
        return arr.copy()

    @property
    def hips(self) -> np.ndarray:
        """Hip positions in base_link, shape (4, 3), m."""
        return self._derived('hips', lambda: np.stack(
            [FORE_SIGN * self.hip_x, LEFT_SIGN * self.hip_y, np.full(4, self.hip_z)], axis=1))

    @property
    def knee_signs(self) -> np.ndarray:
        """Sign of the knee angle per leg, shape (4,)."""
        return self._derived('knee_signs', lambda: np.array(
            [self.knee_sign_fore] * 2 + [self.knee_sign_hind] * 2, dtype=float))

    @property
    def stance_z(self) -> float:
        """Stretched stance foot height in base_link (m, negative: below the hips)."""
        return self.hip_z - self.stance_depth

    def _stance(self) -> np.ndarray:
        p = self.hips
        p[:, 2] = self.stance_z
        return p

    @property
    def nominal_stance(self) -> np.ndarray:
        """Stretched stance foot positions in base_link, shape (4, 3), m."""
        return self._derived('nominal_stance', self._stance)

    @property
    def workspace_low(self) -> np.ndarray:
        """Lower corner of each foot's workspace box in base_link, shape (4, 3)."""
        return self._derived('workspace_low', lambda: self.nominal_stance - np.array(
            [self.ws_x_half, self.ws_y_half, self.ws_z_down]))

    @property
    def workspace_high(self) -> np.ndarray:
        """Upper corner of each foot's workspace box in base_link, shape (4, 3)."""
        return self._derived('workspace_high', lambda: self.nominal_stance + np.array(
            [self.ws_x_half, self.ws_y_half, self.ws_z_up]))

    def servo_by_joint(self) -> Dict[str, ServoCalibration]:
        """Servo calibration keyed by joint name."""
        return {s.joint: s for s in self.servos}


def load_robot_config(path=None) -> RobotConfig:
    """
    Load and validate ``robot.yaml``.

    :param path: file path; the shipped ``config/robot.yaml`` when None.
    :raises ValueError: naming the file and key on a malformed or invalid file.
    """
    path = Path(path) if path else config_path('robot.yaml')
    try:
        doc = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ValueError(f'{path}: cannot read robot config ({exc.strerror})') from None
    except yaml.YAMLError as exc:
        raise ValueError(f'{path}: malformed YAML ({exc})') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('robot'), dict):
        raise ValueError(f'{path}: expected a mapping with a "robot" section')
    r = doc['robot']
    where = f'{path}: robot'
    body = section(r, 'body', where)
    leg = section(r, 'leg', where)
    ws = section(r, 'workspace', where)
    servo = section(r, 'servo', where)
    knee = section(r, 'knee_sign', where)
    size = body.get('size', [0.45, 0.18, 0.07])
    if not (isinstance(size, list) and len(size) == 3):
        raise ValueError(f'{where}.body.size: expected [length, width, height]')
    limits = {}
    for joint, default in RobotConfig().joint_limits.items():
        lim = section(r, 'joint_limits', where).get(joint, list(default))
        if not (isinstance(lim, list) and len(lim) == 2 and lim[0] < lim[1]):
            raise ValueError(f'{where}.joint_limits.{joint}: expected [min, max], min < max')
        limits[joint] = (float(lim[0]), float(lim[1]))
    servos = []
    sdoc = section(doc, 'servos', str(path))
    if sdoc:
        tpr = number(sdoc, 'ticks_per_rad', 651.8986, f'{path}: servos')
        center = int(number(sdoc, 'center', 2048, f'{path}: servos'))
        joints = section(sdoc, 'joints', f'{path}: servos')
        missing = [j for j in JOINT_NAMES if j not in joints]
        if missing:
            raise ValueError(f'{path}: servos.joints: missing {", ".join(missing)}')
        unknown = [j for j in joints if j not in JOINT_NAMES]
        if unknown:
            raise ValueError(f'{path}: servos.joints: unknown joint(s) {", ".join(unknown)}')
        ids = set()
        for j in JOINT_NAMES:
            s = joints[j]
            sid = s.get('id')
            if not isinstance(sid, int) or not 0 <= sid <= 252:
                raise ValueError(f'{path}: servos.joints.{j}.id: expected an integer 0..252')
            if sid in ids:
                raise ValueError(f'{path}: servos.joints.{j}.id: duplicate id {sid}')
            ids.add(sid)
            direction = s.get('direction', 1)
            if direction not in (-1, 1):
                raise ValueError(f'{path}: servos.joints.{j}.direction: must be -1 or 1')
            servos.append(ServoCalibration(
                joint=j, servo_id=sid,
                zero_offset=number(s, 'zero_offset', 0.0, f'{path}: servos.joints.{j}'),
                direction=int(direction),
                ticks_per_rad=number(s, 'ticks_per_rad', tpr, f'{path}: servos.joints.{j}'),
                center=center))
    return RobotConfig(
        body_size=tuple(float(v) for v in size),
        body_mass=number(body, 'mass', 3.3, f'{where}.body'),
        leg_mass=number(leg, 'mass', 0.30, f'{where}.leg'),
        thigh_length=number(leg, 'thigh_length', 0.11, f'{where}.leg'),
        shank_length=number(leg, 'shank_length', 0.11, f'{where}.leg'),
        foot_radius=number(leg, 'foot_radius', 0.0075, f'{where}.leg'),
        hip_x=number(r, 'hip_x', 0.225, where), hip_y=number(r, 'hip_y', 0.10, where),
        hip_z=number(r, 'hip_z', 0.0, where),
        knee_sign_fore=int(knee.get('fore', -1)), knee_sign_hind=int(knee.get('hind', 1)),
        stance_depth=number(r, 'stance_depth', 0.1875, where),
        ws_z_down=number(ws, 'z_down', 0.0125, f'{where}.workspace'),
        ws_z_up=number(ws, 'z_up', 0.0425, f'{where}.workspace'),
        ws_x_half=number(ws, 'x_half', 0.05, f'{where}.workspace'),
        ws_y_half=number(ws, 'y_half', 0.04, f'{where}.workspace'),
        joint_limits=limits,
        servo_max_torque=number(servo, 'max_torque', 5.0, f'{where}.servo'),
        servo_max_speed=number(servo, 'max_speed', 6.0, f'{where}.servo'),
        servo_protocol=str(sdoc.get('protocol', 'dynamixel2')),
        servos=tuple(servos),
        source=str(path),
    )
