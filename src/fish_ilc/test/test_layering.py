"""The ILC stands without the G-MPC: ilc_node, IlcController and the policy import nothing of fish_gmpc, and
ilc_node's warm-up compiles GetRef's kernels only (the demonstrations, which need the expert, still use it)."""

import json
import subprocess
import sys

PROBE = r'''
import json, sys
import fish_ilc.ilc_node, fish_ilc.controller, fish_ilc.policy
from fish_core.getref import warm_up
warm_up()
print(json.dumps(sorted(m for m in sys.modules if m.split('.')[0] in ('fish_gmpc', 'fish_ilc', 'fish_core'))))
'''


def test_ilc_node_imports_and_compiles_nothing_of_the_gmpc():
    r = subprocess.run([sys.executable, '-c', PROBE], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    modules = json.loads(r.stdout.strip().splitlines()[-1])
    assert 'fish_ilc.ilc_node' in modules and 'fish_core.getref' in modules     # the probe imported them
    assert [m for m in modules if m.startswith('fish_gmpc')] == []
