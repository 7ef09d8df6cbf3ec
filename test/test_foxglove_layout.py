"""The shipped Foxglove layout refers to topics and fields the graph really publishes."""
import json
from pathlib import Path
import re

import pytest

from trampoline_quadruped.ros import qos

ROOT = Path(__file__).resolve().parents[1]
LAYOUT = json.loads((ROOT / 'foxglove' / 'trampoline.json').read_text())
PANEL_TYPES = {'3D', 'Plot', 'StateTransitions', 'DiagnosticSummary'}


def _leaves(node):
    if isinstance(node, str):
        return [node]
    return _leaves(node['first']) + _leaves(node['second'])


def _paths():
    for pid, cfg in LAYOUT['configById'].items():
        for p in cfg.get('paths', []):
            yield pid, p['value']


def _message_class(type_name):
    pkg, sub, name = type_name.split('/')
    return getattr(__import__(f'{pkg}.{sub}', fromlist=[name]), name)


def _resolve(type_name, fields):
    """Walk ``fields`` (names, no indexes) through the message types; return the leaf type."""
    for field in fields:
        cls = _message_class(type_name)
        types = cls.get_fields_and_field_types()
        assert field in types, f'{type_name} has no field {field!r}'
        t = types[field]
        t = re.sub(r'^sequence<(.*)>$', r'\1', t)
        t = re.sub(r'\[\d*\]$', '', t)
        type_name = t.replace('/', '/msg/') if '/' in t else t
    return type_name


def test_layout_tree_and_panels():
    ids = set(LAYOUT['configById'])
    assert sorted(_leaves(LAYOUT['layout'])) == sorted(ids)
    assert {i.split('!')[0] for i in ids} == PANEL_TYPES
    three_d = LAYOUT['configById']['3D!robot']
    assert three_d['followTf'] == 'base_link'
    assert three_d['topics']['/robot_description']['visible'] is True


@pytest.mark.parametrize('panel, path', list(_paths()))
def test_every_plotted_path_exists(panel, path):
    m = re.match(r'^(/[A-Za-z0-9_/]+?)\.(.*)$', path)
    assert m, path
    topic, rest = m.groups()
    assert topic in qos.CONTRACT, f'{panel}: {topic} is not a contract topic'
    filters = re.findall(r'\{(\w+)=="([^"]*)"\}', rest)
    fields = [re.sub(r'\[.*?\]|\{.*?\}', '', f) for f in rest.split('.')]
    leaf = _resolve(qos.CONTRACT[topic][0], fields)
    assert leaf in ('double', 'string', 'octet', 'uint8'), (path, leaf)
    for key, value in filters:
        # A diagnostics filter names a status the node really publishes: '<node>: <task>'.
        assert key == 'name'
        node, task = value.split(': ')
        source = (ROOT / 'trampoline_quadruped' / 'nodes' / f'{node}.py').read_text()
        assert f"Diagnostics(self, '{task}'" in source, value
