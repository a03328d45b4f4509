"""The shipped Foxglove layout shows what the graph and the relay serve: the markers in the tank frame,
the robot and its reference, the commands, the diagnostics."""

import json
import os
import re

from fish_viz.relay import RELAY

LAYOUT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'layouts', 'fish.json')


def load():
    with open(LAYOUT) as f:
        return json.load(f)


def panels(node):
    """Panel ids of a mosaic layout tree."""
    if isinstance(node, str):
        return [node]
    return panels(node['first']) + panels(node['second'])


def topics_named(config):
    """Every /topic a panel's config names (in message paths, topic settings, diagnostics)."""
    return set(re.findall(r'"(/[a-z_/]+?)(?:[."\[])', json.dumps(config)))


def test_every_panel_of_the_mosaic_is_configured_and_every_configured_panel_shown():
    layout = load()
    assert sorted(panels(layout['layout'])) == sorted(layout['configById'])


def test_the_3d_panel_follows_the_tank_and_shows_the_markers():
    (three_d,) = [c for k, c in load()['configById'].items() if k.startswith('3D!')]
    assert three_d['followTf'] == 'tank'
    assert three_d['topics']['/fish/markers']['visible'] is True


def test_the_diagnostics_panels_read_diagnostics():
    diag = [c for k, c in load()['configById'].items() if k.startswith('Diagnostic')]
    assert len(diag) == 2 and all(c['topicToRender'] == '/diagnostics' for c in diag)


def test_the_plots_show_the_robot_and_its_reference():
    values = [p['value'] for k, c in load()['configById'].items() if k.startswith('Plot!') for p in c['paths']]
    assert '/fish/odom.pose.pose.position.x' in values and '/fish/reference.pose.position.x' in values


def test_every_topic_the_layout_reads_is_relayed_by_default():
    relayed = {t if t.startswith('/') else '/' + t for t in RELAY.defaults()['topics']}
    named = set().union(*(topics_named(c) for c in load()['configById'].values()))
    assert named and named <= relayed, named - relayed
