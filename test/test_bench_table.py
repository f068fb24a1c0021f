"""bench/run_all.py reads the figure lines the benchmarks print."""

import importlib.util
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / 'bench'
spec = importlib.util.spec_from_file_location('run_all', BENCH / 'run_all.py')
run_all = importlib.util.module_from_spec(spec)
spec.loader.exec_module(run_all)

PRINTED = '''sled_ros streaming benchmark (bench/stream.py), domain 3, loopback only

time_scale 1, 1 kHz: samples received  27433 of 27433 (100.00 %)  [target all]  met
  simulator CPU                        31.0 % of one core  [target <= 30 %]  MISSED
agreement over 0.3 s                   7.5e-03 of peak |y|  [target (info)]
'''


def test_figure_lines_are_read_with_their_targets_and_verdicts():
    assert run_all.parse(PRINTED) == [
        ('time_scale 1, 1 kHz: samples received', '27433 of 27433 (100.00 %)', 'all', 'met'),
        ('simulator CPU', '31.0 % of one core', '<= 30 %', 'MISSED'),
        ('agreement over 0.3 s', '7.5e-03 of peak |y|', '(info)', ''),
    ]


def test_the_markdown_table_escapes_the_cells():
    table = run_all.markdown([('sim_speed', *run_all.parse(PRINTED)[2])]).splitlines()
    assert table[2] == '| sim_speed | agreement over 0.3 s | 7.5e-03 of peak \\|y\\| | (info) |  |'
    assert all(line.count('|') - line.count('\\|') == 6 for line in table)


def test_every_benchmark_prints_its_figures_in_that_form():
    for bench in BENCH.glob('*.py'):
        if bench.name != 'run_all.py':
            assert "[target {target}]" in bench.read_text(), bench.name
