"""
The Fast DDS profile the package's processes start with: user data over UDP loopback.

Why (docs/PERFORMANCE.md, "No shared memory between the graph's processes"): under
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` rmw_fastrtps (Jazzy) gives every participant a
shared-memory transport of its own, whatever the environment or an XML profile says. When a
process opens another's shared-memory port, Fast DDS 2.14 checks that the port's listener
is alive, and on a healthy idle port that check can sleep 333 ms while holding the lock
every publisher of the process needs. In separate node processes that stalls one input of
the foot mux past its 30 ms stale limit: the robot stops in safe stance at start-up or
when a recorder joins.

The transport list cannot be changed here, but the locators a participant announces for its
topics can: a default profile whose ``defaultUnicastLocatorList`` is UDPv4 127.0.0.1 keeps
the shared-memory transport with nothing to carry, so no process opens another's port.
Discovery already runs over UDP in this range.

:func:`apply` sets ``FASTRTPS_DEFAULT_PROFILES_FILE`` to the shipped
``config/fastdds_localhost.xml`` before rclpy starts, only where it fits:

* the discovery range is ``LOCALHOST`` (the profile announces 127.0.0.1 only, which would
  cut a ``SUBNET`` graph off from other machines);
* the middleware is Fast DDS (``RMW_IMPLEMENTATION`` unset or ``rmw_fastrtps_*``);
* the user has no profile of their own (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
  ``FASTDDS_DEFAULT_PROFILES_FILE`` set: theirs is used);
* ``TRAMPOLINE_DDS_PROFILE`` is not ``off``. It may also name another profile file.

Child processes inherit the variable, so a graph started by ``trampoline run
--separate-processes`` and the bench's processes all share the choice. A process that
does not use the profile (``ros2 topic echo``, rviz) still announces shared-memory locators;
the graph's processes open its port when it joins, as before.

This module does not import rclpy: it must run before rclpy loads the middleware.
"""
import os
from pathlib import Path
from typing import MutableMapping, Optional, Tuple

#: the variable Fast DDS 2.x (Jazzy) reads its default XML profile from
PROFILE_VAR = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: the name Fast DDS 3 reads; a user's value in either is respected
PROFILE_VARS = (PROFILE_VAR, 'FASTDDS_DEFAULT_PROFILES_FILE')
#: ``off`` keeps Fast DDS's defaults; a path uses that profile instead of the shipped one
CHOICE_VAR = 'TRAMPOLINE_DDS_PROFILE'
PROFILE_NAME = 'fastdds_localhost.xml'


def _localhost(environ) -> bool:
    rng = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper()
    if rng:
        return rng == 'LOCALHOST'
    # rcl (Jazzy) still maps the deprecated ROS_LOCALHOST_ONLY=1 to LOCALHOST when the
    # range is not set
    return environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1'


def choose(environ=None) -> Tuple[Optional[str], str]:
    """
    Return ``(profile path or None, why)`` for the environment ``environ``.

    The path is the one :func:`apply` would set; None leaves Fast DDS as configured.
    Raises FileNotFoundError when ``TRAMPOLINE_DDS_PROFILE`` names a file that is not there.
    """
    env = os.environ if environ is None else environ
    for var in PROFILE_VARS:
        if env.get(var):
            return None, f"{var} is set: the user's profile"
    choice = env.get(CHOICE_VAR, '').strip()
    if choice.lower() == 'off':
        return None, f'{CHOICE_VAR}=off: Fast DDS defaults'
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    if rmw and not rmw.startswith('rmw_fastrtps'):
        return None, f'RMW_IMPLEMENTATION={rmw}: not Fast DDS'
    if not _localhost(env):
        return None, 'discovery range is not LOCALHOST: Fast DDS defaults'
    if choice:
        path = Path(choice).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f'{CHOICE_VAR}={choice}: no such file')
        return str(path.resolve()), f'{CHOICE_VAR}'
    from ..core.robot import config_path
    path = config_path(PROFILE_NAME)
    if not path.is_file():
        raise FileNotFoundError(f'the shipped Fast DDS profile is missing: {path}')
    return str(path), 'shipped: user data over UDP loopback, no shared memory'


def apply(environ: Optional[MutableMapping[str, str]] = None) -> Optional[str]:
    """
    Set ``FASTRTPS_DEFAULT_PROFILES_FILE`` as :func:`choose` decides; return the profile.

    ``environ`` defaults to ``os.environ``. The profile returned is the one now in effect
    (None: Fast DDS's own configuration).

    Call it before ``rclpy.init``: Fast DDS reads the variable once, when the first
    participant of the process is made. Calling it again changes nothing.
    """
    env = os.environ if environ is None else environ
    path, _why = choose(env)
    if path is not None:
        env[PROFILE_VAR] = path
    return env.get(PROFILE_VAR) or env.get(PROFILE_VARS[1]) or None


def apply_or_report(prog: str) -> bool:
    """
    Run :func:`apply` for a ``main()``; False after a bad ``TRAMPOLINE_DDS_PROFILE``.

    The error goes to stderr as one line, ``prog: error: ...``; the caller exits with 2.
    """
    import sys
    try:
        apply()
    except FileNotFoundError as exc:
        print(f'{prog}: error: {exc}', file=sys.stderr)
        return False
    return True
