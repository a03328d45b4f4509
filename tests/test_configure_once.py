"""Configure once (issue 23): gmpc_node checks a parameter once and builds the solver's config once, at start-up
and per `ros2 param set`; the change reaches the solver between steps; a refused change changes nothing; and
use_sim_time cannot be flipped at run time (issue 26)."""

import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = r'''
import json
import rclpy
from rclpy.parameter import Parameter
from fish_core import schema
from fish_gmpc import controller as gc, gmpc_node

counts = {}
real_check, real_config = schema.Param.check, gc.gmpc_config


def count(key):
    counts[key] = counts.get(key, 0) + 1


def param_check(self, value):
    count(f'checked {self.name}')
    return real_check(self, value)


def gmpc_config(values=None):
    count('config built')
    return real_config(values)


schema.Param.check, gc.gmpc_config = param_check, gmpc_config
rclpy.init(args=['--ros-args', '-p', 'lookahead:=0.04'])
node = gmpc_node.GmpcNode()
out = {'start-up': dict(counts)}


def set_and_apply(name, value):
    counts.clear()
    result = node.set_parameters([Parameter(name, value=value)])[0]
    node.pool.submit(lambda: None).result()          # the worker applied what was queued before it
    c = node.controller
    return {'successful': result.successful, 'reason': result.reason, 'counts': dict(counts),
            'value': c.values[name], 'solver': c.solver.config.cost.__dict__}


out['lookahead'] = set_and_apply('lookahead', 0.03)
out['refused'] = set_and_apply('on_time_min', 0.95)
out['array'] = set_and_apply('cost_weights', [5.0, 5.0, 2.0])
flip = node.set_parameters([Parameter('use_sim_time', value=True)])[0]
out['use_sim_time'] = {'successful': flip.successful, 'reason': flip.reason,
                       'value': node.get_parameter('use_sim_time').value}
node.destroy_node()
rclpy.shutdown()
print(json.dumps(out))
'''


@pytest.mark.integration        # a process that builds and spins gmpc_node
def test_gmpc_node_checks_once_and_builds_its_config_once_per_change(domain_id):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONPATH=os.pathsep.join(os.path.join(ROOT, 'src', d) for d in sorted(os.listdir(os.path.join(
                   ROOT, 'src')))))
    r = subprocess.run([sys.executable, '-c', PROBE], env=env, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    start = out['start-up']
    assert start['checked lookahead'] == 1 and start['config built'] == 1
    assert start['checked horizon'] == 1           # every parameter once, not only the one given
    change = out['lookahead']
    assert change['successful'] and change['value'] == 0.03
    assert change['counts'] == {'checked lookahead': 1, 'config built': 1}
    assert abs(change['solver']['lookahead_mm'] - 30.0) < 1e-9                 # in the solver's mm
    refused = out['refused']
    assert not refused['successful'] and 'on-time range' in refused['reason']   # the schema's rule, once
    assert refused['value'] == 0.2 and refused['counts'] == {'checked on_time_min': 1}
    array = out['array']                            # rclpy hands arrays as array('d'): taken as a list
    assert array['successful'], array['reason']
    assert array['value'] == [5.0, 5.0, 2.0] and array['solver']['weights'] == [5.0, 5.0, 2.0]
    flip = out['use_sim_time']                      # every node's clock is fixed at start (fish_ros.params)
    assert not flip['successful'] and 'fixed at start' in flip['reason'] and flip['value'] is False
