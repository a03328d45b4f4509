"""Start-up errors, every node and every command-line tool: a bad start-up input (a parameter out of range
or of the wrong type, on the command line or in a params file; a params file that is missing, a folder or
not YAML; an unknown parameter name; a --ros-args syntax error; a file the node or tool cannot use) ends it
with exit status 2 and exactly one line `[fatal] ...` that names the parameter, option or file, never a
Traceback.

Nodes start alone on a domain of their own (ros_probe.exit_of_lone_node, the colcon install); the plain
Python CLIs are called in-process (main(argv), SystemExit caught), and once each as a process. What is
refused and why: fish_ros.ros_node.run, fish_ros.params (nodes), fish_core.startup (the CLIs), and
fish_core.path / fish_core.validation for path_publisher's path file (its rules: src/fish_gmpc/test/
test_path_file.py).
"""

import glob
import math
import os
import subprocess
import sys
import time

import pytest
import yaml

from ros_probe import NodeStarted, exit_of_lone_node, exit_of_node_in_process

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TRANSITIONS = os.path.join(ROOT, 'src', 'fish_core', 'fish_core', 'data', 'transitions.npz')

BINARY = bytes(range(256)) * 8
BEZIER_MM = 'x,y\n50,400\n350,400\n500,350\n500,100\n'      # the paper's turn, in mm instead of m
CALIBRATION = ('format: fish_tracker.calibration.v1\nimage_width: 640\nimage_height: 480\nplane_height_m: 0.01\n'
               'homography: [[0.001, 0.0, 0.0], [0.0, 0.001, 0.0], [0.0, 0.0, 1.0]]\ncamera_matrix: null\n'
               'distortion_coefficients: null\nmethod: points\nreprojection_rms_px: 0.1\n')
FILES = {       # name -> content, written into the test's tmp_path; '{tmp}' in arguments is that folder
    'binary.bin': BINARY,
    'mm.csv': BEZIER_MM,
    'outside.csv': 'x,y\n0.10,0.10\n0.90,0.10\n',
    'header.csv': 'x,y\n',
    'three.csv': 'x,y\n0.1,0.1,0\n0.2,0.2,0\n',
    'huge.csv': 'x,y\n' + '0.1,0.2\n0.3,0.2\n' * 40000,     # 640 kB: more rows than max_path_poses
    'notyaml.yaml': 'a: [unclosed\n',
    'text.txt': 'a text file, not a folder\n',
    'list.yaml': '- 1\n- 2\n',
    # calibration files: one field each unusable (the others as calibrate_camera writes them)
    **{f'cal_{name}.yaml': CALIBRATION.replace(old, new) for name, old, new in (
        ('nan_k', 'camera_matrix: null', 'camera_matrix: [[.nan, 0, 320], [0, 500, 240], [0, 0, 1]]'),
        ('zero_k', 'camera_matrix: null', 'camera_matrix: [[0, 0, 0], [0, 0, 0], [0, 0, 0]]'),
        ('negsize', 'image_width: 640', 'image_width: -640'),
        ('plane_nan', 'plane_height_m: 0.01', 'plane_height_m: .nan'))},
    'nomatch.yaml': 'nobody_node:\n  ros__parameters:\n    use_sim_time: true\n',
    # the simulation graph's sections, one key a typo
    'typo.yaml': ''.join(f'{k}:\n  ros__parameters:\n    use_sim_time: true\n' for k in (
        '/**/fdm_sim_node', '/**/path_publisher', '/gmpc_nod', '/**/recorder_node')),
}


def params(executable, **values):
    """A params file (its content) setting `values` for `executable`."""
    return {f'/**/{executable}': {'ros__parameters': values}}


# (executable's package, executable, ros args ('{params}': the params file of `given`), given params, fragment
#  the [fatal] line must contain)
NODE_CASES = [
    # --- path_publisher: every class of argument error once (ros_node.run does them before any node code)
    ('fish_gmpc', 'path_publisher', ['-p', 'spacing:=1.0'], None, 'spacing must be in [0.0001, 0.05]'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{params}'], params('path_publisher', spacing='dense'),
     'spacing must be a number'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{params}'], params('path_publisher', tank_margin=1),
     'tank_margin must be a floating-point number (write 1.0, not 1)'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{params}'], params('path_publisher', spacng=0.002),
     'unknown parameter(s) spacng'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{tmp}/missing.yaml'], None, 'missing.yaml: no such file'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{tmp}/notyaml.yaml'], None, 'notyaml.yaml: not YAML'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{tmp}/binary.bin'], None, 'binary.bin: not YAML'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{tmp}'], None, 'is a directory'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{tmp}/list.yaml'], None, 'list.yaml: not a params file'),
    ('fish_gmpc', 'path_publisher', ['-p'], None, 'cannot start ROS: Failed to parse ROS arguments'),
    ('fish_gmpc', 'path_publisher', ['-p', 'spacing'], None, "parameter override rule: '-p spacing'"),
    ('fish_gmpc', 'path_publisher', ['--no-such-flag'], None, 'unknown ROS argument(s) --no-such-flag'),
    ('fish_gmpc', 'path_publisher', ['--', 'spacing:=0.002'], None, 'unexpected argument(s) spacing:=0.002'),
    # a params file with no section for the node (rcl would start it on its defaults, use_sim_time false)
    ('fish_gmpc', 'gmpc_node', ['--params-file', '{params}'], {'nobody_node': {'ros__parameters': {'horizon': 5}}},
     '{tmp}/params.yaml: no section applies to /gmpc_node (its sections: /nobody_node)'),
    ('fish_gmpc', 'gmpc_node', ['--params-file', '{params}'], {'/gmpc_nod': {'ros__parameters': {'horizon': 5}}},
     'no section applies to /gmpc_node (its sections: /gmpc_nod)'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{params}'], {'/*/path_publisher': {'ros__parameters': {}}},
     'no section applies to /path_publisher'),          # * is one namespace token: not the root namespace
    ('fish_gmpc', 'path_publisher', ['-r', '__ns:=/fish2', '--params-file', '{params}'],
     {'path_publisher': {'ros__parameters': {}}}, 'no section applies to /fish2/path_publisher'),
    ('fish_gmpc', 'path_publisher', ['--params-file', '{params}', '--params-file', '{tmp}/nomatch.yaml'],
     params('path_publisher', spacing=0.002), 'nomatch.yaml: no section applies to /path_publisher'),
    # --- path_publisher's path file: checked before anything is built from it
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/mm.csv'], None, 'look like millimetres'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/binary.bin'], None, 'binary.bin: a binary file'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/huge.csv'], None, 'huge.csv: larger than'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/outside.csv'], None, 'outside the 0.6 m tank'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/header.csv'], None, 'at least two x,y rows'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/three.csv'], None, 'row 2 is not "x,y"'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}/missing.csv'], None, 'missing.csv: cannot read'),
    ('fish_gmpc', 'path_publisher', ['-p', 'path_file:={tmp}'], None, 'a directory, not a CSV file'),
    # --- path_publisher's frame: the controllers refuse a path in any frame but their world_frame
    ('fish_gmpc', 'path_publisher', ['-p', "frame_id:=''"], None, "frame_id '': the controllers take a path only "
     "in their world_frame 'tank'"),
    ('fish_gmpc', 'path_publisher', ['-p', 'frame_id:=map'], None, "frame_id 'map': the controllers"),
    ('fish_gmpc', 'path_publisher', ['-p', 'frame_id:=/tank'], None, "frame_id '/tank': the controllers"),
    # --- every other node: a parameter rclpy refuses (range or type) and the files it reads
    ('fish_gmpc', 'gmpc_node', ['-p', 'horizon:=0'], None, 'horizon must be in [1, 100]'),
    ('fish_gmpc', 'gmpc_node', ['--params-file', '{params}'], params('gmpc_node', lookahead='far'),
     'lookahead must be a number'),
    ('fish_gmpc', 'gmpc_node', ['--params-file', '{params}'], params('gmpc_node', horizn=12),
     'unknown parameter(s) horizn'),
    ('fish_gmpc', 'gmpc_node', ['-p', 'fdm_file:={tmp}/missing.pt'], None, 'missing.pt'),
    ('fish_gmpc', 'gmpc_node', ['-p', 'cost_weights:=[-5.0,5.0,1.0]'], None, 'cost_weights must be in >= 0, got -5.0'),
    ('fish_gmpc', 'gmpc_node', ['-p', 'cost_weights:=[0.0,0.0,0.0]'], None,
     'cost_weights [0.0, 0.0, 0.0] are all zero'),
    ('fish_ilc', 'ilc_node', ['--params-file', '{params}'], params('ilc_node', lookahead=[0.05]),
     'lookahead must be a number'),
    ('fish_ilc', 'ilc_node', ['-p', 'model_file:={tmp}/missing.pt'], None, 'missing.pt'),
    ('fish_record', 'excitation_node', ['--params-file', '{params}'], params('excitation_node', steps=-1),
     'steps must be in [0, 10000000]'),
    ('fish_record', 'excitation_node', ['--params-file', '{params}'], params('excitation_node', sead=3),
     'unknown parameter(s) sead'),
    ('fish_record', 'excitation_node', ['-p', 'tank_size:=0.3'], None, 'unknown parameter(s) tank_size'),  # TANK_SIZE_M
    ('fish_record', 'recorder_node', ['-p', "topics:=['']", '-p', 'output:={tmp}/bag'], None,
     "topics[0] = '': not a topic name (topic name must not be empty string)"),        # was: every topic
    ('fish_record', 'recorder_node', ['--params-file', '{params}'],
     params('recorder_node', topics=['fish/odom', ''], output='bag'), "topics[1] = '': not a topic name"),
    ('fish_record', 'recorder_node', ['-p', "topics:=['fish odom']"], None, "topics[0] = 'fish odom': not a topic"),
    ('fish_record', 'recorder_node', ['-p', "topics:=['/fish//odom']"], None, "must not contain repeated '/'"),
    ('fish_fdm_sim', 'fdm_sim_node', ['--params-file', '{params}'], params('fdm_sim_node', initial_pose=[1, 2, 3]),
     'initial_pose must be a list of floating-point numbers'),
    ('fish_fdm_sim', 'fdm_sim_node', ['-p', 'fdm_file:={tmp}'], None, '{tmp}'),
    ('fish_tracker', 'tracker_node', ['--params-file', '{params}'], params('tracker_node', fps=0.0),
     'fps must be in [1, 240]'),
    ('fish_tracker', 'tracker_node', ['-p', 'calibration_file:={tmp}/binary.bin'], None, "'{tmp}/binary.bin'"),
    ('fish_tracker', 'tracker_node', ['-p', 'calibration_file:={tmp}/cal_nan_k.yaml'], None,
     "'{tmp}/cal_nan_k.yaml': camera_matrix has NaN or infinite values"),
    ('fish_tracker', 'tracker_node', ['-p', 'calibration_file:={tmp}/cal_zero_k.yaml'], None,
     "'{tmp}/cal_zero_k.yaml': camera_matrix focal lengths fx = 0, fy = 0 px"),
    ('fish_tracker', 'tracker_node', ['-p', 'calibration_file:={tmp}/cal_negsize.yaml'], None,
     "'{tmp}/cal_negsize.yaml': image_width = -640"),
    ('fish_tracker', 'tracker_node', ['-p', 'calibration_file:={tmp}/cal_plane_nan.yaml'], None,
     "'{tmp}/cal_plane_nan.yaml': plane_height_m = nan"),
    ('fish_bridge', 'bridge_node', ['--params-file', '{params}'], params('bridge_node', port=''), 'port is empty'),
    ('fish_bridge', 'bridge_node', ['--params-file', '{params}'], params('bridge_node', baudrate='fast'),
     'baudrate must be a number'),
    ('fish_emulation', 'robot_emulator', ['--params-file', '{params}'], params('robot_emulator', link_path=''),
     "link_path '': empty"),
    ('fish_emulation', 'robot_emulator', ['-p', 'link_path:={tmp}/text.txt/link'], None, 'link_path'),
    ('fish_emulation', 'robot_emulator', ['-p', 'drop_rate:=2.0'], None, 'drop_rate must be in [0, 1]'),
    ('fish_emulation', 'camera_emulator', ['--params-file', '{params}'],
     params('camera_emulator', image_reliability='sometimes'), 'image_reliability must be one of'),
    ('fish_viz', 'live_view', ['--params-file', '{params}'], params('live_view', rate=0.0), 'rate must be in'),
    ('fish_viz', 'live_view', ['--params-file', '{params}'], params('live_view', use_sim_time='yes'),
     'use_sim_time'),
    ('fish_viz', 'foxglove_relay', ['--params-file', '{params}'], params('foxglove_relay', port=70000),
     'port must be in [0, 65535]'),
    # from test_interfaces_doc (they were node processes there): a value on the command line rclpy types as a
    # string, one out of the descriptor's range, a list of the wrong length, not a choice
    ('fish_gmpc', 'path_publisher', ['-p', 'spacing:=dense'], None, 'spacing must be a number'),
    ('fish_fdm_sim', 'fdm_sim_node', ['-p', 'seed:=-3'], None, 'seed must be in'),
    ('fish_fdm_sim', 'fdm_sim_node', ['-p', 'initial_pose:=[0.1, 0.2]'], None, 'must have 3 elements'),
    ('fish_fdm_sim', 'fdm_sim_node', ['-p', 'model:=mujoco'], None, 'must be one of fdm, plant'),
]


def write_files(tmp_path):
    for name, content in FILES.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    # data sets: one tuple of the shipped set; the shipped set with its on-times in us instead of ms
    from fish_core import dataset
    data, meta = dataset.load(TRANSITIONS)
    dataset.save(str(tmp_path / 'one.npz'), {k: v[:1] for k, v in data.items()}, meta)
    dataset.save(str(tmp_path / 'us.npz'), {**data, 'action': data['action'] * 1000.0}, meta)


def fill(items, tmp_path):
    return [a.replace('{tmp}', str(tmp_path)).replace('{params}', str(tmp_path / 'params.yaml')) for a in items]


def assert_one_fatal(status, text, fragment):
    """Exit status 2, exactly one line that starts with [fatal] and contains `fragment`, no Traceback."""
    fatal = [line for line in text.splitlines() if line.startswith('[fatal]')]
    assert status == 2 and len(fatal) == 1 and fragment in fatal[0] and 'Traceback' not in text, \
        f'status {status}, expected one [fatal] line with {fragment!r}:\n{text}'


def given_file(tmp_path, given):
    write_files(tmp_path)
    if given is not None:
        (tmp_path / 'params.yaml').write_text(yaml.safe_dump(given))


@pytest.mark.parametrize('package, executable, args, given, fragment', NODE_CASES,
                         ids=[f'{c[1]}-{i}' for i, c in enumerate(NODE_CASES)])
def test_a_bad_start_up_input_is_refused_by_the_nodes_run(monkeypatch, capfd, tmp_path, domain_id, package,
                                                          executable, args, given, fragment):
    """Every row, in this process: the node's own main() (its setup.cfg entry point) through
    fish_ros.ros_node.run, with the arguments its process gets; run() returns the status it would exit with."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    given_file(tmp_path, given)
    status = exit_of_node_in_process(monkeypatch, tmp_path, package, executable, fill(args, tmp_path))
    out, err = capfd.readouterr()
    assert_one_fatal(status, out + err, fragment.replace('{tmp}', str(tmp_path)))


@pytest.mark.parametrize('domain', ['233', 'abc', '-1'])
def test_a_ros_domain_id_fast_dds_cannot_take_is_refused_by_run(monkeypatch, capfd, tmp_path, domain):
    monkeypatch.setenv('ROS_DOMAIN_ID', domain)
    status = exit_of_node_in_process(monkeypatch, tmp_path, 'fish_viz', 'live_view', [])
    out, err = capfd.readouterr()
    assert_one_fatal(status, out + err, f'ROS_DOMAIN_ID={domain}: must be an integer from 0 to 232')


# one row of NODE_CASES per kind of refusal, as a node process: the installed executable wires run() in, exits
# with its status and prints the [fatal] line into its log
PROCESS_KINDS = {
    'bad value': 0, 'unknown parameter': 3, 'params file not YAML': 5, '--ros-args syntax': 9,
    'unknown ROS argument': 11, 'no section for the node': 13, 'a file the node reads': 18,
}


@pytest.mark.integration
@pytest.mark.parametrize('kind', list(PROCESS_KINDS))
def test_a_bad_start_up_input_ends_the_node_with_one_fatal_line(ros_env, tmp_path, kind):
    package, executable, args, given, fragment = NODE_CASES[PROCESS_KINDS[kind]]
    given_file(tmp_path, given)
    status, log = exit_of_lone_node(ros_env, tmp_path, package, executable, fill(args, tmp_path))
    assert_one_fatal(status, log, fragment.replace('{tmp}', str(tmp_path)))


@pytest.mark.integration
def test_a_ros_domain_id_fast_dds_cannot_take_ends_the_node_with_one_fatal_line(ros_env, tmp_path):
    # Fast DDS would print its own error and exit with 1 for 233 (port numbers overflow)
    status, log = exit_of_lone_node({**ros_env, 'ROS_DOMAIN_ID': '233'}, tmp_path, 'fish_viz', 'live_view', [])
    assert_one_fatal(status, log, 'ROS_DOMAIN_ID=233: must be an integer from 0 to 232')


GOOD_VALUES = {'ros__parameters': {'spacing': 0.002, 'tank_margin': 0.05}}
# (params file content, namespace): sections that do apply to path_publisher there
GOOD_STARTS = [
    ({'/**/path_publisher': GOOD_VALUES}, '/'),
    ({'/*/path_publisher': GOOD_VALUES}, '/fish2'),
    ({'fish2': {'path_publisher': GOOD_VALUES}, 'other_node': {'ros__parameters': {'x': 1}}}, '/fish2'),
]
METRES = 'x,y\n0.05,0.40\n0.35,0.40\n0.50,0.10\n'


def good_start_args(tmp_path, content, namespace):
    (tmp_path / 'm.csv').write_text(METRES)
    (tmp_path / 'params.yaml').write_text(yaml.safe_dump(content))
    return ['-r', f'__ns:={namespace}', '--params-file', str(tmp_path / 'params.yaml'),
            '-p', f'path_file:={tmp_path / "m.csv"}']


@pytest.mark.parametrize('content, namespace', GOOD_STARTS, ids=[f'{i}-{c[1]}' for i, c in enumerate(GOOD_STARTS)])
def test_a_good_start_passes_runs_checks(monkeypatch, capfd, tmp_path, domain_id, content, namespace):
    """The other side, in this process: path_publisher with a CSV in metres and a params file of known names,
    whose section applies to it, is built and goes on to spin (NodeStarted), with no [fatal] line."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    with pytest.raises(NodeStarted):
        exit_of_node_in_process(monkeypatch, tmp_path, 'fish_gmpc', 'path_publisher',
                                good_start_args(tmp_path, content, namespace))
    out, err = capfd.readouterr()
    assert '[fatal]' not in out + err, out + err


@pytest.mark.integration
def test_a_good_start_is_not_refused(ros_env, tmp_path):
    """The other side, as a process: path_publisher publishes its path, keeps running and stops with 0."""
    from fish_bringup.runner import Graph
    content, namespace = GOOD_STARTS[2]
    with Graph(ros_env, str(tmp_path / 'logs')) as graph:
        node = graph.start('fish_gmpc', 'path_publisher', ros_args=good_start_args(tmp_path, content, namespace))
        deadline = time.monotonic() + 60.0
        while 'published' not in node.log_tail() and node.alive() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert 'published' in node.log_tail() and node.alive(), node.log_tail()
        codes = graph.stop()
    assert codes['path_publisher'] == 0 and '[fatal]' not in node.log_tail()


def broken_files(tmp_path):
    """kind -> (a broken FDM file, a broken ILC file)."""
    import torch

    from fish_core import fdm
    from fish_ilc.policy import IlcNet
    out = {}
    good_fdm, good_ilc = fdm.FDM(), IlcNet(200.0, 900.0)
    for kind in ('wrong structure', 'NaN weights', 'garbage'):
        files = []
        for name, model in (('fdm', good_fdm), ('ilc', good_ilc)):
            f = tmp_path / f'{name}_{kind.replace(" ", "_")}.pt'
            if kind == 'garbage':
                f.write_bytes(b'\x00\xffnot a model' * 10)
            else:
                model.save(str(f), {})
                blob = torch.load(str(f), weights_only=True)
                if kind == 'wrong structure':
                    blob['state_dict'].pop('net.0.bias')
                else:
                    blob['state_dict']['net.0.weight'][0, 0] = math.nan
                torch.save(blob, str(f))
            files.append(str(f))
        out[kind] = files
    return out


WORDS = {'wrong structure': "missing ['net.0.bias']", 'NaN weights': 'non-finite', 'garbage': 'cannot load'}
NODES = [('fish_fdm_sim', 'fdm_sim_node', 'fdm_file', 0), ('fish_gmpc', 'gmpc_node', 'fdm_file', 0),
         ('fish_ilc', 'ilc_node', 'model_file', 1)]


@pytest.mark.parametrize('kind', list(WORDS))
@pytest.mark.parametrize('package, executable, param, which', NODES, ids=[n[1] for n in NODES])
def test_a_broken_model_file_is_refused_by_the_nodes_run(monkeypatch, capfd, tmp_path, domain_id, kind, package,
                                                         executable, param, which):
    """Every node that loads a model file, every kind of broken file, in this process (as the bad inputs above;
    the loaders' rules: src/fish_core/test/test_model_files.py)."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    f = broken_files(tmp_path)[kind][which]
    status = exit_of_node_in_process(monkeypatch, tmp_path, package, executable, ['-p', f'{param}:={f}'])
    out, err = capfd.readouterr()
    assert_one_fatal(status, out + err, WORDS[kind])
    assert f in out + err


@pytest.mark.integration
def test_a_broken_model_file_ends_the_node_with_fatal(ros_env, tmp_path):
    """One of them as a node process (gmpc_node, a file that is no model at all)."""
    f = broken_files(tmp_path)['garbage'][0]
    status, log = exit_of_lone_node(ros_env, tmp_path, 'fish_gmpc', 'gmpc_node', ['-p', f'fdm_file:={f}'])
    assert_one_fatal(status, log, f'{WORDS["garbage"]}')
    assert f in log


# (module whose main(argv) runs the tool, argv ('{tmp}': the test's folder), fragment of the [fatal] line)
CLI_CASES = [
    ('fish_core.fdm_train', ['--data', '{tmp}/missing.npz', '--out', '{tmp}/m.pt'], "--data: '{tmp}/missing.npz': "
     'no such file'),
    ('fish_core.fdm_train', ['--data', '{tmp}/binary.bin', '--out', '{tmp}/m.pt'], 'binary.bin'),
    ('fish_core.fdm_train', ['--data', TRANSITIONS, '--out', '{tmp}/m.pt', '--batch-size', '0'],
     '--batch-size: must be at least 1, got 0'),
    ('fish_core.fdm_train', ['--data', TRANSITIONS, '--out', '{tmp}/m.pt', '--lr', 'nan'], '--lr: needs a finite'),
    ('fish_core.fdm_train', ['--data', TRANSITIONS, '--out', '{tmp}/text.txt/m.pt'], 'is not a directory'),
    ('fish_core.fdm_train', ['--out', '{tmp}/m.pt'], 'the following arguments are required: --data'),
    ('fish_core.fdm_train', ['--data', '{tmp}/one.npz', '--out', '{tmp}/m.pt'], "--data {tmp}/one.npz: 1 tuple(s) "
     'are too few: training needs at least 3 at val_fraction 0.2'),
    ('fish_core.fdm_train', ['--data', '{tmp}/one.npz', '{tmp}/one.npz', '--out', '{tmp}/m.pt', '--val-fraction',
                             '0.9'], '2 tuple(s) are too few: training needs at least 16 at val_fraction 0.9'),
    ('fish_core.fdm_train', ['--data', '{tmp}/us.npz', '--out', '{tmp}/m.pt'], "--data {tmp}/us.npz: action of "
     "tuple 0 = (769289, 838929) ms: outside the firmware's on-time range [0, 1500] ms"),
    ('fish_ilc.train', ['--out-dir', '{tmp}/ilc', '--fdm', '{tmp}/binary.bin'], '--fdm cannot load FDM'),
    ('fish_ilc.train', ['--out-dir', '{tmp}/ilc', '--workers', '0'], '--workers: must be at least 1'),
    ('fish_ilc.train', ['--out-dir', '{tmp}/text.txt'], 'is a file, not a directory'),
    ('fish_ilc.train', ['--out-dir', '{tmp}/ilc', '--lookahead', '5'], '--lookahead: must be at most 1'),
    ('fish_fdm_sim.collect', ['--out', '{tmp}/d.npz', '--wall-margin', 'nan'], '--wall-margin: needs a finite'),
    ('fish_fdm_sim.collect', ['--out', '{tmp}/d.npz', '--wall-margin', '0.25'], '--wall-margin: must be less than'),
    ('fish_fdm_sim.collect', ['--out', '{tmp}/d.npz', '--on-time-range', '0.9,0.2'], 'on-time range is empty'),
    ('fish_fdm_sim.collect', ['--out', '{tmp}/text.txt/d.npz'], 'is not a directory'),
    ('fish_tracker.calibrate_camera', ['--image', '{tmp}/missing.png', '--aruco', '--out', '{tmp}/c.yaml'],
     "--image '{tmp}/missing.png': no such file"),
    ('fish_tracker.calibrate_camera', ['--image', '{tmp}/binary.bin', '--aruco', '--out', '{tmp}/c.yaml'],
     'cannot be read'),
    ('fish_tracker.calibrate_camera', ['--image', '{tmp}/binary.bin', '--aruco', '--tank-size', '-1', '--out',
                                       '{tmp}/c.yaml'], '--tank-size: must be more than 0'),
    ('fish_emulation.render_camera', ['--out', '{tmp}/r', '--seconds', 'nan'], '--seconds: needs a finite'),
    ('fish_emulation.render_camera', ['--out', '{tmp}/r', '--start', '5,5,0'], 'outside the 0.6 m tank'),
    ('fish_emulation.render_camera', ['--out', '{tmp}/text.txt'], 'is a file, not a directory'),
    ('fish_bringup.sim', ['--params', '{tmp}/missing.yaml', '--out', '{tmp}/o'], "--params '{tmp}/missing.yaml'"),
    ('fish_bringup.sim', ['--params', '{tmp}/notyaml.yaml', '--out', '{tmp}/o'], 'not YAML'),
    ('fish_bringup.sim', ['--params', '{tmp}/list.yaml', '--out', '{tmp}/o'], 'its top level is a list'),
    ('fish_bringup.sim', ['--path', '{tmp}/missing.csv', '--out', '{tmp}/o'], "--path '{tmp}/missing.csv'"),
    ('fish_bringup.sim', ['--params', '{tmp}/nomatch.yaml', '--out', '{tmp}/o'], "--params '{tmp}/nomatch.yaml': "
     'no section for recorder_node, path_publisher, gmpc_node, fdm_sim_node (its sections: nobody_node)'),
    ('fish_bringup.sim', ['--params', '{tmp}/typo.yaml', '--out', '{tmp}/o'], 'no section for gmpc_node (its '
     'sections: fdm_sim_node, path_publisher, gmpc_nod, recorder_node)'),
    ('fish_bringup.sim', ['--params', '{tmp}/typo.yaml', '--controller', 'ilc', '--out', '{tmp}/o'],
     'no section for ilc_node'),
    ('fish_bringup.real', ['--params', '{tmp}/nomatch.yaml', '--emulate', '--out', '{tmp}/o'], 'no section for '
     'recorder_node, robot_emulator, camera_emulator, tracker_node, path_publisher, gmpc_node, bridge_node'),
    ('fish_bringup.sim', ['--set', 'gmpc_node.horizon=[1', '--out', '{tmp}/o'], 'the value is not YAML'),
    ('fish_bringup.sim', ['--set', 'gmpc_nod.horizon=5', '--out', '{tmp}/o'], 'no node gmpc_nod'),
    ('fish_bringup.sim', ['--domain-id', '233', '--out', '{tmp}/o'], '--domain-id: must be at most 232'),
    ('fish_bringup.sim', ['--max-steps', '0', '--out', '{tmp}/o'], '--max-steps: must be at least 1'),
    ('fish_bringup.sim', ['--out', '{tmp}/text.txt'], 'is a file, not a directory'),
    ('fish_bringup.real', ['--calibration', '{tmp}/missing.yaml', '--out', '{tmp}/o'], '--calibration'),
    ('fish_bringup.real', ['--timeout', '-1', '--out', '{tmp}/o'], '--timeout: must be more than 0'),
    ('fish_bringup.collect', ['--steps', '0', '--out', '{tmp}/o'], '--steps: must be at least 1'),
    # an output where nothing can be written (root passes os.access: writing is tried), before any work
    ('fish_core.fdm_train', ['--data', TRANSITIONS, '--out', '/proc/x.pt'], "--out: '/proc/x.pt': cannot make a "
     'file in /proc'),
    ('fish_fdm_sim.collect', ['--out', '/proc/x.npz'], "--out: '/proc/x.npz': cannot make a file in /proc"),
    ('fish_fdm_sim.collect', ['--out', '/sys/x.npz'], "--out: '/sys/x.npz': cannot make a file in /sys"),
    ('fish_ilc.train', ['--out-dir', '/proc/ilc_out', '--rounds', '0'], "--out-dir: '/proc/ilc_out': cannot make "
     'a file in /proc'),
    ('fish_bringup.sim', ['--out', '/proc/redteam_out'], "--out: '/proc/redteam_out': cannot make a file in /proc"),
    ('fish_bringup.real', ['--out', '/proc/x/y'], 'cannot make a file in /proc'),
    ('fish_bringup.collect', ['--out', '/proc/x'], 'cannot make a file in /proc'),
    ('fish_experiments.results', ['--no-run', '--out', '{tmp}/none', '--doc', '{tmp}/r.md'], 'results.json, which '
     'does not exist'),
    ('fish_experiments.results', ['--jobs', '0', '--out', '{tmp}/none', '--doc', '{tmp}/r.md'],
     '--jobs: must be at least'),
    ('fish_experiments.results', ['--executor', 'cluster', '--out', '{tmp}/none', '--doc', '{tmp}/r.md'],
     "--executor 'cluster': expected 'local', 'ray'"),
]


@pytest.mark.parametrize('module, argv, fragment', CLI_CASES, ids=[f'{c[0].split(".")[-1]}-{i}'
                                                                   for i, c in enumerate(CLI_CASES)])
def test_a_bad_start_up_input_ends_the_tool_with_one_fatal_line(tmp_path, capsys, module, argv, fragment):
    import importlib
    write_files(tmp_path)
    main = importlib.import_module(module).main
    try:
        status = main(fill(argv, tmp_path))
    except SystemExit as e:
        status = e.code
    assert_one_fatal(status, capsys.readouterr().err, fragment.replace('{tmp}', str(tmp_path)))


def test_a_writable_output_passes_the_check(tmp_path):
    """The other side: a file in an existing folder, an existing file (opened to append, not changed), a folder
    to make below one that exists; the check leaves nothing behind."""
    from fish_core.startup import output_problem
    (tmp_path / 'old.npz').write_bytes(b'kept')
    assert output_problem(str(tmp_path / 'new.npz')) is None
    assert output_problem(str(tmp_path / 'old.npz')) is None
    assert output_problem(str(tmp_path / 'a' / 'b'), makes_folders=True, kind='dir') is None
    assert output_problem(str(tmp_path), kind='dir') is None
    assert sorted(os.listdir(tmp_path)) == ['old.npz'] and (tmp_path / 'old.npz').read_bytes() == b'kept'


def _no_space(*_args, **_kwargs):
    raise OSError(28, 'No space left on device')


def _tiny_demonstrations(starts, settings, workers, executor=None):
    import numpy as np
    return {'state': np.zeros((2, 6)), 'features': np.zeros((2, 8)), 'action': np.full((2, 2), 500.0)}, \
        [{'rmse_mm': 1.0, 'reached_end': True}]


# (module whose main(argv) runs the tool, argv, what fails: (module, attribute, replacement), fragment): the
# output could be made at the start, writing it after the work fails (a full disk): one [fatal] line naming it
WRITE_FAILURES = [
    ('fish_core.fdm_train', ['--data', TRANSITIONS, '--out', '{tmp}/m.pt', '--epochs', '1'],
     [('fish_core.fdm.FDM', 'save', _no_space)], "--out '{tmp}/m.pt': cannot write it: No space left on device"),
    ('fish_fdm_sim.collect', ['--out', '{tmp}/d.npz', '--tuples', '3'], [('fish_core.dataset', 'save', _no_space)],
     "--out '{tmp}/d.npz': cannot write it: No space left on device"),
    ('fish_ilc.train', ['--out-dir', '{tmp}/ilc', '--rounds', '0'],
     [('fish_ilc.demonstrations', 'collect_demonstrations', _tiny_demonstrations),
      ('fish_ilc.demonstrations', 'save', _no_space)],
     "--out-dir '{tmp}/ilc/demonstrations.npz': cannot write it: No space left on device"),
    ('fish_bringup.sim', ['--out', '{tmp}/o', '--no-record'],
     [('fish_bringup.session', 'use_env_here', lambda env: None),      # leave this process's environment alone
      ('fish_bringup.session', 'write_params', _no_space)],
     "run_sim.py: --out '{tmp}/o': cannot write it: No space left on device"),
]


@pytest.mark.parametrize('module, argv, failing, fragment', WRITE_FAILURES,
                         ids=[f'{c[0].split(".")[-1]}-{i}' for i, c in enumerate(WRITE_FAILURES)])
def test_an_output_that_cannot_be_written_at_the_end_is_one_fatal_line(tmp_path, capsys, monkeypatch, module,
                                                                       argv, failing, fragment):
    import importlib
    for owner, name, replacement in failing:
        path, _, attr = owner.rpartition('.')
        target = getattr(importlib.import_module(path), attr) if attr[0].isupper() else importlib.import_module(owner)
        monkeypatch.setattr(target, name, replacement)
    try:
        status = importlib.import_module(module).main(fill(argv, tmp_path))
    except SystemExit as e:
        status = e.code
    assert_one_fatal(status, capsys.readouterr().err, fragment.replace('{tmp}', str(tmp_path)))


def test_a_tool_run_as_a_process_gives_the_fatal_line_too(tmp_path):
    source = os.pathsep.join(glob.glob(os.path.join(ROOT, 'src', 'fish_*')))
    r = subprocess.run([sys.executable, '-m', 'fish_core.fdm_train', '--data', TRANSITIONS, '--out',
                        str(tmp_path / 'm.pt'), '--batch-size', '0'], capture_output=True, text=True, timeout=300,
                       env={**os.environ, 'PYTHONPATH': source})
    assert_one_fatal(r.returncode, r.stderr, '--batch-size: must be at least 1')


@pytest.mark.integration
def test_a_node_that_cannot_start_is_the_start_scripts_fatal_line(ros_env, colcon_install, domain_id, tmp_path):
    """run_sim.py with a path in mm: path_publisher refuses it ([fatal], 2); the script says so in its one
    [fatal] line and exits 2 (the node's own line is in its indented log tail)."""
    write_files(tmp_path)
    r = subprocess.run([sys.executable, '-m', 'fish_bringup.sim', '--path', str(tmp_path / 'mm.csv'), '--out',
                        str(tmp_path / 'out'), '--no-record', '--install', colcon_install, '--domain-id',
                        str(domain_id), '--timeout', '120'], capture_output=True, text=True, timeout=300, env=ros_env)
    assert_one_fatal(r.returncode, r.stderr, 'path_publisher could not start')
    assert 'millimetres' in r.stderr
