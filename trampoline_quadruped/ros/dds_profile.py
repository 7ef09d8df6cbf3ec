"""
The Fast DDS profile the package's processes start with: user data over UDP loopback.

Why (docs/PERFORMANCE.md, "No shared memory between the graph's processes"): under
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps (Jazzy) gives every participant a
shared-memory transport of its own, whatever the environment or an XML profile says. When a
process opens another's shared-memory port, Fast DDS 2.14 checks that the port's listener
is alive, and on a healthy idle port that check can sleep 333 ms while holding the lock
every publisher of the process needs. In separate node processes that stalls one input of
the foot mux past its 30 ms stale limit: the robot stops in safe stance at start-up or
when another process joins.

The transport list cannot be changed here, but the locators a participant announces for its
topics can: a default profile whose ``defaultUnicastLocatorList`` is UDPv4 127.0.0.1 keeps
the shared-memory transport with nothing to carry, so no process opens another's port.
Discovery already runs over UDP in this range.

:func:`apply` sets ``FASTRTPS_DEFAULT_PROFILES_FILE`` to the shipped
``config/fastdds_localhost.xml`` before rclpy starts, only where it fits:

* the discovery range is localhost, as rcl reads it (``LOCALHOST``, a value rcl does not
  know, or ``ROS_LOCALHOST_ONLY=1``); not ``SUBNET``, ``OFF`` or ``SYSTEM_DEFAULT``, where
  127.0.0.1 would cut the graph off from other machines;
* the middleware is Fast DDS (``RMW_IMPLEMENTATION`` unset or ``rmw_fastrtps_*``);
* the user has no profile of their own in ``FASTRTPS_DEFAULT_PROFILES_FILE`` (the name
  Fast DDS 2.14 reads; it does not read ``FASTDDS_DEFAULT_PROFILES_FILE``);
* ``TRAMPOLINE_DDS_PROFILE`` is not ``off``.

Child processes inherit the variable, with ``TRAMPOLINE_DDS_PROFILE_SET`` beside it saying
that it is the package's, so a child with another range or ``TRAMPOLINE_DDS_PROFILE=off``
decides again. A process that does not use the profile (``ros2 topic echo``, rviz, the
``ros2`` daemon) still announces shared-memory locators; the graph's processes open its
port when it joins, as before.

This module does not import rclpy, and must run before rclpy makes its first participant.
"""
import os
from pathlib import Path
import sys
from typing import MutableMapping, Optional, Tuple

#: the variable Fast DDS 2.x (Jazzy) reads its default XML profile from
PROFILE_VAR = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: ``off`` keeps Fast DDS's defaults; unset (or ``on``) lets :func:`choose` decide
CHOICE_VAR = 'TRAMPOLINE_DDS_PROFILE'
#: set beside PROFILE_VAR when the package set it, to the same path
MARK_VAR = 'TRAMPOLINE_DDS_PROFILE_SET'
PROFILE_NAME = 'fastdds_localhost.xml'
#: ROS_AUTOMATIC_DISCOVERY_RANGE values rcl (Jazzy) knows that are not the localhost range
NOT_LOCALHOST = ('SUBNET', 'OFF', 'SYSTEM_DEFAULT')
NOT_INSTALLED = f'{PROFILE_NAME} is not installed: Fast DDS defaults'


def _localhost(environ) -> bool:
    """Whether rcl (Jazzy, ``rcl/src/rcl/init.c``) will use the localhost discovery range."""
    if environ.get('ROS_LOCALHOST_ONLY', '') == '1':
        return True                     # deprecated, and still honoured over the range
    rng = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '')
    if not rng:
        return False                    # the default, SUBNET
    return rng not in NOT_LOCALHOST     # rcl takes a value it does not know as localhost


def shipped_profile() -> Optional[Path]:
    """Return the installed ``fastdds_localhost.xml``, or None when it is not there."""
    from ..core.robot import config_dir
    try:
        path = config_dir(marker=PROFILE_NAME) / PROFILE_NAME
    except FileNotFoundError:
        return None
    return path


def choose(environ=None) -> Tuple[Optional[str], str]:
    """
    Return ``(profile path or None, why)`` for the environment ``environ``.

    The path is the one :func:`apply` would set; None leaves Fast DDS as configured.
    Raises ValueError for a ``TRAMPOLINE_DDS_PROFILE`` other than ``off``, ``on`` or empty.
    """
    env = os.environ if environ is None else environ
    current = env.get(PROFILE_VAR, '')
    if current and current != env.get(MARK_VAR):
        return None, f"{PROFILE_VAR} is set: the user's profile"
    choice = env.get(CHOICE_VAR, '').strip().lower()
    if choice not in ('', 'on', 'off'):
        raise ValueError(f'{CHOICE_VAR}={env.get(CHOICE_VAR)}: use off (Fast DDS defaults) or '
                         f'leave it unset; for a profile of your own set {PROFILE_VAR}')
    if choice == 'off':
        return None, f'{CHOICE_VAR}=off: Fast DDS defaults'
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return None, f'RMW_IMPLEMENTATION={rmw}: not Fast DDS'
    if not _localhost(env):
        return None, 'discovery range is not localhost: Fast DDS defaults'
    path = shipped_profile()
    if path is None:
        return None, NOT_INSTALLED
    return str(path), 'shipped: user data over UDP loopback, no shared memory'


def _apply(env: MutableMapping[str, str]) -> str:
    """Set or clear the package's profile in ``env`` as :func:`choose` decides; its reason."""
    path, why = choose(env)
    ours = env.get(MARK_VAR)
    if path is not None:
        env[PROFILE_VAR] = path
        env[MARK_VAR] = path
    elif ours is not None:
        if env.get(PROFILE_VAR) == ours:
            del env[PROFILE_VAR]
        del env[MARK_VAR]
    return why


def apply(environ: Optional[MutableMapping[str, str]] = None) -> Optional[str]:
    """
    Set ``FASTRTPS_DEFAULT_PROFILES_FILE`` as :func:`choose` decides; return the profile.

    ``environ`` defaults to ``os.environ``. The profile returned is the one now in effect
    (None: Fast DDS's own configuration). A profile the package set before (a parent's) is
    decided again and removed where it no longer fits; the user's own is never touched.
    """
    env = os.environ if environ is None else environ
    _apply(env)
    return env.get(PROFILE_VAR) or None


def apply_or_report(prog: str) -> bool:
    """
    Run :func:`apply` for a ``main()``; False after a bad ``TRAMPOLINE_DDS_PROFILE``.

    The error goes to stderr as one line, ``prog: error: ...``; the caller exits with 2.
    A shipped profile that is not installed leaves Fast DDS's defaults, with a warning.
    """
    try:
        why = _apply(os.environ)
    except ValueError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return False
    if why == NOT_INSTALLED:
        print(f'{prog}: warning: {PROFILE_NAME} is not installed; Fast DDS starts with its '
              'defaults (shared memory between processes)', file=sys.stderr)
    return True
