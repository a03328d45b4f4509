"""The executors (fish_experiments.executors): the local pool and a Ray started here on loopback give the same
numbers for the same seeded episodes; a worker on another commit refuses; graph episodes take domains of their
own; results.py writes the same doc from either executor and never imports rclpy."""

import argparse
import json
import os
import subprocess
import sys

import pytest

from fish_experiments import domains, executors, three_robots
from fish_experiments.executors import CommitMismatch, executor_spec, make_executor
from fish_experiments.three_robots import loop_key

# a small ROS-free sweep: two robots, both models, a paper start and a grid start (plant noise seeded, sim.yaml's)
ONLY = [loop_key(robot, model, 'L20', 'paper', start) for robot in ('default', 'fast') for model in ('fdm', 'plant')
        for start in ('on', 'g13')]


@pytest.fixture(scope='module')
def ray_executor():
    """A Ray started by the test for the module (loopback only), shut down after."""
    ex = make_executor('ray', jobs=2)
    yield ex
    ex.close()


def test_executor_specs_parse_and_refuse_as_documented():
    for ok in ('local', 'ray', 'ray://10.0.0.1:10001', 'head.cluster:6379', 'auto'):
        assert executor_spec(ok) == ok
    for bad in ('', 'threads', 'ray://nohost', 'http://x'):
        with pytest.raises(argparse.ArgumentTypeError, match='--executor'):
            executor_spec(bad)
    with pytest.raises(ValueError, match='module-level'):
        list(make_executor('local', 1).as_completed(lambda x: x, [1]))


def test_local_ray_listens_on_loopback_only(ray_executor):
    import ray
    nodes = ray.nodes()
    assert [n['NodeManagerAddress'] for n in nodes] == ['127.0.0.1']
    assert os.environ['RAY_USAGE_STATS_ENABLED'] == '0'


def test_the_local_pool_and_ray_give_the_same_loop_episodes(ray_executor):
    local = three_robots.run_loop(make_executor('local', 2), ONLY)
    remote = three_robots.run_loop(ray_executor, ONLY)
    assert sorted(local['summaries']) == sorted(ONLY)
    strip = {k: {f: v for f, v in s.items() if f not in ('commit', 'host')} for k, s in local['summaries'].items()}
    assert strip == {k: {f: v for f, v in s.items() if f not in ('commit', 'host')}
                     for k, s in remote['summaries'].items()}
    assert local['trajectories'] == remote['trajectories']
    commit = executors.code_commit()
    for run in (local, remote):
        assert {(s['commit'], s['host']) for s in run['summaries'].values()} == {(commit, executors.host())}


def test_map_keeps_the_order_of_the_items(ray_executor):
    items = [(loop_key('slow', 'fdm', 'L50', 'paper', s), 'slow', 'fdm', 'L50', 'paper', s, pose)
             for s, pose in (('on', (0.10, 0.40, 0.0)), ('above', (0.10, 0.45, 0.0)))]
    assert [v[0] for v in ray_executor.map(three_robots.loop_episode, items)] == [it[0] for it in items]


def test_a_worker_on_another_commit_refuses(ray_executor):
    item = executors.pickle.dumps(1)
    with pytest.raises(CommitMismatch, match='runs commit .* the driver 0{40}: check out 0{40} on that node'):
        executors.run_task('builtins:abs', item, None, '0' * 40)
    with pytest.raises(CommitMismatch, match='the driver 0{40}'):
        ray_executor._run('builtins:abs', [item], None, '0' * 40, False).__next__()


def test_graph_episodes_on_one_host_take_different_domains(tmp_path, monkeypatch):
    monkeypatch.setattr(domains.tempfile, 'gettempdir', lambda: str(tmp_path))
    with domains.claimed(150, 3) as a, domains.claimed(150, 3) as b, domains.claimed(150, 3) as c:
        assert sorted((a, b, c)) == [150, 151, 152]
    with domains.claimed(150, 3) as again:
        assert again == 150                     # released at the end of the block


def run_results(tmp_path, executor, name):
    """results.py --sections robots-loop --only ONLY in a fresh process: (doc text, results.json, rclpy imported)."""
    out, doc = tmp_path / f'out_{name}', tmp_path / f'doc_{name}' / 'results.md'
    doc.parent.mkdir()
    code = ('import sys; from fish_experiments import results; '
            f'code = results.main(["--sections", "robots-loop", "--only", {",".join(ONLY)!r}, "--executor", '
            f'{executor!r}, "--out", {str(out)!r}, "--doc", {str(doc)!r}]); '
            'print("RCLPY", "rclpy" in sys.modules); sys.exit(code)')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-3000:]
    return doc.read_text(), json.loads((out / 'results.json').read_text()), 'RCLPY True' in r.stdout


@pytest.mark.integration        # results.py in a process, with a Ray of its own
def test_results_robots_loop_writes_the_same_doc_from_local_and_ray(tmp_path):
    local_doc, local_json, local_rclpy = run_results(tmp_path, 'local', 'local')
    ray_doc, ray_json, ray_rclpy = run_results(tmp_path, 'ray', 'ray')
    assert local_doc == ray_doc and '27-start grid' in local_doc
    assert not local_rclpy and not ray_rclpy
    assert 'Ray' not in local_doc and 'executor' not in local_doc.lower() and executors.host() not in local_doc
    for run, spec in ((local_json, 'local'), (ray_json, 'ray')):
        assert run['last_run']['executor'] == spec
        assert all(s['commit'] == executors.code_commit() and s['host'] == executors.host()
                   for s in run['robots']['summaries'].values())


def test_dagger_demonstrations_and_labels_are_the_same_on_ray(ray_executor):
    import numpy as np

    from fish_core import assets
    from fish_ilc import demonstrations
    settings = demonstrations.ExpertSettings(fdm_file=assets.shipped(assets.FDM), max_steps=3)
    starts = [(0.10, 0.45, 0.0), (0.05, 0.35, 0.1)]
    local, local_summaries = demonstrations.collect_demonstrations(starts, settings, workers=2)
    remote, remote_summaries = demonstrations.collect_demonstrations(starts, settings, executor=ray_executor)
    assert local_summaries == remote_summaries
    for k in local:
        np.testing.assert_array_equal(local[k], remote[k])
    states = [[np.array([0.10, 0.45, 0.0, 0.0, 0.0, 0.0])], [np.array([0.05, 0.35, 0.1, 0.01, 0.0, 0.0])]]
    rows = demonstrations.label_rollouts(states, settings, workers=2)
    assert repr(rows) == repr(demonstrations.label_rollouts(states, settings, executor=ray_executor))


def test_a_graph_episode_on_ray_takes_its_own_domain_and_returns_its_files(ray_executor, tmp_path):
    """One short run_sim.py episode as a Ray task: a domain from the test's own range, the files back here,
    and no rclpy imported in this (the driver's) process by it (results.py's own run: the test above)."""
    from fish_experiments import results
    first = 180 + os.getpid() % 20          # (a range of this test's own)
    had_rclpy = 'rclpy' in sys.modules      # (another test of this session may have imported it)
    task = ('probe', ['--controller', 'gmpc', '--model', 'fdm', '--start', 'on', '--set', 'gmpc_node.mode=fast',
                      '--max-steps', '2', '--no-record'], str(tmp_path), first, 2, [], None)
    (done,) = ray_executor.as_completed(results.graph_episode, [task], threads=True)
    name, summary, files = done.value
    assert name == 'probe' and summary['steps'] == 2
    assert set(files) == set(results.EPISODE_FILES) and json.loads(files['summary.json'])['steps'] == 2
    assert ('rclpy' in sys.modules) == had_rclpy


def test_the_start_layer_and_the_ilc_import_nothing_of_the_experiments():
    src = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for pkg in ('fish_bringup', 'fish_ilc'):
        for folder, _, names in os.walk(os.path.join(src, pkg, pkg)):
            for name in names:
                if name.endswith('.py'):
                    text = open(os.path.join(folder, name)).read()
                    assert 'import fish_experiments' not in text and 'from fish_experiments' not in text, name
