"""
Full ``ros2msg`` message definitions, built as rosbag2's MCAP storage builds them.

rosbag2 (``rosbag2_storage_mcap/message_definition_cache.cpp``) stores, per schema, the
root type's ``.msg`` text followed by each dependency once, depth first in sorted order::

    <root .msg text>
    ================================================================================
    MSG: std_msgs/Header
    <Header.msg text>
    ...

The dependency names are written as the field types spell them (``pkg/Type``, without
``/msg/``). The ``.msg`` files are read from ``<prefix>/share/<pkg>/msg/`` of every prefix
in ``AMENT_PREFIX_PATH`` and of the running interpreter's prefix (the venv with the PyPI
ROS 2 wheels installs them there). Types the PyPI wheels lack but the package writes itself
(``tf2_msgs/msg/TFMessage``, see :data:`BUILTIN_MSG_TEXTS`) fall back to the text here, the
one copy the recorder, ``foxglove_server`` and the tests use.
"""
import os
from pathlib import Path
import re
import sys
from typing import Dict, Iterable, List, Optional, Set, Tuple

#: Same expressions as rosbag2_storage_mcap (C++ ECMAScript ``^`` = start of text only).
_PACKAGE_TYPENAME = re.compile(r'^([a-zA-Z][a-zA-Z0-9_]*)/((?:msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$')
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_CONSTANT = re.compile(r'^\S+\s+[A-Za-z0-9_]+\s*=')
PRIMITIVE_TYPES = frozenset((
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string'))
DELIMITER = '=' * 80 + '\n'
#: ``.msg`` texts of types not on PyPI that the package serializes itself (recording/cdr.py),
#: verbatim from their ROS 2 Jazzy packages; a ``.msg`` file found on disk wins.
BUILTIN_MSG_TEXTS = {
    ('tf2_msgs', 'TFMessage'): 'geometry_msgs/TransformStamped[] transforms\n',
}


class DefinitionNotFoundError(LookupError):
    """No ``.msg`` file was found for a type (or the type name is not ``pkg/[msg/]Type``)."""


def share_dirs() -> List[Path]:
    """Candidate ``share`` directories, AMENT_PREFIX_PATH first, then this interpreter's."""
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes += [sys.prefix, sys.base_prefix]
    out: List[Path] = []
    for prefix in prefixes:
        share = Path(prefix) / 'share'
        if share.is_dir() and share not in out:
            out.append(share)
    return out


def split_type(name: str) -> Tuple[str, str]:
    """``'pkg/msg/Type'`` or ``'pkg/Type'`` -> ``('pkg', 'Type')``; ValueError otherwise."""
    match = _PACKAGE_TYPENAME.match(name)
    if not match:
        raise ValueError(f'message type {name!r} is not pkg/msg/Type or pkg/Type')
    return match.group(1), match.group(3)


def parse_dependencies(text: str, package: str) -> Set[str]:
    """Non-primitive field types of one ``.msg`` text, as ``pkg/Type`` names."""
    deps = set()
    for match in _FIELD_TYPE.finditer(text):
        ftype = match.group(1)
        if ftype in PRIMITIVE_TYPES:
            continue
        deps.add(ftype if '/' in ftype else f'{package}/{ftype}')
    return deps


class MessageDefinitionCache:
    """
    Loads ``.msg`` texts and concatenates full definitions; caches both.

    :param search: ``share`` directories to search (default :func:`share_dirs`).
    """

    def __init__(self, search: Optional[Iterable[Path]] = None):
        self._search = list(search) if search is not None else share_dirs()
        self._texts: Dict[Tuple[str, str], str] = {}
        self._full: Dict[str, str] = {}

    def msg_text(self, name: str) -> str:
        """Return the raw ``.msg`` text of ``name``; DefinitionNotFoundError if none."""
        try:
            key = split_type(name)
        except ValueError as exc:
            raise DefinitionNotFoundError(str(exc)) from None
        if key not in self._texts:
            pkg, typ = key
            for share in self._search:
                path = share / pkg / 'msg' / f'{typ}.msg'
                if path.is_file():
                    self._texts[key] = path.read_text(encoding='utf-8')
                    break
            else:
                if key in BUILTIN_MSG_TEXTS:
                    self._texts[key] = BUILTIN_MSG_TEXTS[key]
                    return self._texts[key]
                raise DefinitionNotFoundError(
                    f'no {pkg}/msg/{typ}.msg under {", ".join(map(str, self._search))}')
        return self._texts[key]

    def full_text(self, name: str) -> str:
        """
        Return the full ``ros2msg`` definition of ``name`` (``pkg/msg/Type``) as rosbag2 has it.

        :raises DefinitionNotFoundError: the type or one of its dependencies has no ``.msg``.
        """
        if name in self._full:
            return self._full[name]
        seen: Set[str] = set()

        def append(type_name: str, depth: int) -> str:
            if depth <= 0:
                raise DefinitionNotFoundError(f'definition of {name} recurses too deeply')
            pkg, _ = split_type(type_name)
            text = self.msg_text(type_name)
            result = text
            for dep in sorted(parse_dependencies(text, pkg)):
                if dep not in seen:
                    seen.add(dep)
                    result += '\n' + DELIMITER + f'MSG: {dep}\n' + append(dep, depth - 1)
            return result

        self._full[name] = append(name, 50)
        return self._full[name]

    def has_header(self, name: str) -> bool:
        """Tell whether the first field of ``name`` is a ``std_msgs/Header`` (CDR 4..12)."""
        try:
            pkg, _ = split_type(name)
            text = self.msg_text(name)
        except DefinitionNotFoundError:
            return False
        for line in text.splitlines():
            line = line.split('#', 1)[0].strip()
            if not line:
                continue
            if _CONSTANT.match(line):
                continue
            ftype = line.split()[0]
            if '/' not in ftype and ftype not in PRIMITIVE_TYPES:
                ftype = f'{pkg}/{ftype}'
            return ftype in ('std_msgs/Header', 'std_msgs/msg/Header')
        return False
