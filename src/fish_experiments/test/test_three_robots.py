"""The three-robot section's cases, loop episode and doc text, without ROS (fish_experiments.three_robots)."""

import pytest

from fish_bringup import sim
from fish_experiments import three_robots
from fish_experiments.three_robots import (
    AGREE_MM,
    OBJECTIVES,
    STARTS,
    TARGETS,
    agreement,
    case_name,
    graph_cases,
    loop_episode,
    loop_items,
    loop_key,
    section,
    target_lines,
)
from fish_fdm_sim.plant import ROBOTS


def test_graph_cases_cover_every_robot_objective_model_and_start_once():
    cases = list(graph_cases())
    names = [n for n, _, _ in cases]
    assert len(names) == len(set(names)) == 3 * 3 * 2 * 3 + 2 * 3      # fast everywhere, faithful contouring
    for name, _, argv in cases:
        args = sim.build_parser().parse_args(argv)                       # run_sim.py accepts them
        params = {(node, k): v for node, k, v in args.set}
        assert args.robot in ROBOTS and args.controller == 'gmpc'
        mode = params[('gmpc_node', 'mode')]
        assert (mode == 'faithful') == ('faithful' in name)
        assert params[('gmpc_node', 'cost')] in ('lookahead', 'contouring')
    # faithful look-ahead rows are the G-MPC section's own episodes
    assert case_name('default', 'L50', 'fdm', 'above', 'faithful') == 'gmpc_L50_fdm_above'


def test_loop_items_are_the_papers_starts_the_grid_and_the_own_paths():
    items = list(loop_items())
    per = 3 * 2 * 3                                    # robots x models x objectives
    assert len(items) == per * (3 + 27 + 3 + 3)
    assert len({it[0] for it in items}) == len(items)
    on = next(it for it in items if it[0] == loop_key('slow', 'plant', 'L20', 'paper', 'on'))
    assert on[-1] == (0.10, 0.40, 0.0)


def test_a_loop_episode_reports_the_graphs_summary_fields():
    key, summary, traj = loop_episode((loop_key('default', 'fdm', 'L20', 'paper', 'on'), 'default', 'fdm', 'L20',
                                       'paper', 'on', (0.10, 0.40, 0.0)))
    assert set(summary) == {'rmse_mm', 'max_error_mm', 'steps', 'reached_end', 'sim_s'}
    assert summary['reached_end'] and summary['rmse_mm'] < 2.0
    assert summary['sim_s'] >= 0.4 * summary['steps'] and len(traj) == summary['steps'] + 1


def result(rmse, steps=30, reached=True, sim_s=40.0, max_error=50.0):
    return {'rmse_mm': rmse, 'max_error_mm': max_error, 'steps': steps, 'reached_end': reached, 'sim_s': sim_s}


@pytest.mark.parametrize('diff, steps, agrees', [(0.0, 30, True), (AGREE_MM, 30, True), (AGREE_MM * 1.5, 30, False),
                                                 (0.0, 31, False)])
def test_agreement_of_graph_and_loop_on_both_sides_of_the_threshold(diff, steps, agrees):
    graph = {case_name('fast', 'L20', 'plant', 'on'): result(5.0)}
    loop = {loop_key('fast', 'plant', 'L20', 'paper', 'on'): result(5.0 + diff, steps)}
    compared, agree, worst, bad = agreement(graph, loop)
    assert (compared, agree) == (1, int(agrees)) and worst == pytest.approx(diff)
    assert bad == ([] if agrees else [case_name('fast', 'L20', 'plant', 'on')])


def contouring_graph(default_on, off, steps_c, steps_20, variant_on=0.5, plant_factor=1.0):
    graph = {}
    for start in STARTS:
        graph[case_name('default', 'L20', 'fdm', start)] = result(1.0, steps_20)
        for robot in ROBOTS:
            rmse = (default_on if robot == 'default' else variant_on) if start == 'on' else off
            graph[case_name(robot, 'contouring', 'fdm', start)] = result(rmse, steps_c)
            graph[case_name(robot, 'contouring', 'plant', start)] = result(rmse * plant_factor, steps_c)
    return graph


@pytest.mark.parametrize('default_on, off, steps_c, verdict', [
    (TARGETS['default_on_mm'], TARGETS['default_off_mm'], 33, 'met'),          # on the bounds: met
    (TARGETS['default_on_mm'] + 0.01, TARGETS['default_off_mm'], 33, 'missed'),
    (0.3, TARGETS['default_off_mm'] + 0.01, 33, 'missed'),
    (0.3, 9.0, 34, 'missed'),                                                    # 34 > 1.10 x 30
])
def test_default_robot_targets_on_both_sides(default_on, off, steps_c, verdict):
    line = target_lines(contouring_graph(default_on, off, steps_c, 30), {})[0]
    assert line.startswith('- default robot') and line.count('missed') == (verdict == 'missed')


@pytest.mark.parametrize('factor, verdict', [(TARGETS['plant_factor'], 'met'), (TARGETS['plant_factor'] + 0.05,
                                                                                 'missed')])
def test_plant_within_factor_of_the_fdm_sim(factor, verdict):
    grid = {loop_key(r, 'fdm', 'contouring', 'paper', f'g{i:02d}'): result(5.0) for r in ROBOTS for i in range(27)}
    lines = target_lines(contouring_graph(0.3, 9.0, 30, 30, plant_factor=factor), grid)
    assert lines[-1].startswith('- slow and fast robots on the plant') and f': {verdict} (' in lines[-1]
    assert all('every grid start reaches the end: met (27/27)' in line for line in lines[1:3])


def test_a_grid_start_that_misses_the_end_misses_the_target():
    grid = {loop_key(r, 'fdm', 'contouring', 'paper', f'g{i:02d}'): result(5.0, reached=i != 3)
            for r in ROBOTS for i in range(27)}
    lines = target_lines(contouring_graph(0.3, 9.0, 30, 30), grid)
    assert 'every grid start reaches the end: missed (26/27)' in lines[1]


def test_section_renders_without_contouring_or_loop_runs():
    graph = {case_name(r, o, m, s): result(10.0) for r in ROBOTS for o in ('L50', 'L20') for m in ('fdm', 'plant')
             for s in STARTS}
    text = '\n'.join(section(graph, None, 'results'))
    assert text.startswith('## Three robots') and '- no contouring runs yet.' in text
    assert text.count('| contouring | FDM sim | - / - / - | - / - / - | - / - / - | - / - / - | - |') == 3 + 1   # slots
    assert '27-start grid' not in text                                     # no loop results yet
    assert set(OBJECTIVES) == {'L50', 'L20', 'contouring'} and three_robots.PREFIX == 'robots_'


def test_the_reading_compares_contouring_with_l20_on_the_grid():
    grid = {}
    for i in range(27):
        grid[loop_key('slow', 'fdm', 'contouring', 'paper', f'g{i:02d}')] = result(5.0, steps=90, sim_s=60.0)
        grid[loop_key('slow', 'fdm', 'L20', 'paper', f'g{i:02d}')] = result(10.0, steps=45, sim_s=80.0)
    (line,) = three_robots.reading_lines(grid)
    assert line.startswith('- slow robot: contouring against L = 20 mm on the grid, FDM sim: better (median RMSE '
                           '5.00 against 10.00 mm), 2.00× the steps (median 90 against 45) and 0.75× the seconds')
