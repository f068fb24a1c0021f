"""The benchmarks' figure lines (sled_ros.bench_lines): what a benchmark prints, bench/run_all.py reads."""

from pathlib import Path

from sled_ros.bench_lines import format_figures, markdown, parse_figures

BENCH = Path(__file__).resolve().parents[1] / 'bench'
ROWS = [('time_scale 1, 1 kHz: samples received', '27433 of 27433 (100.00 %)', 'all', True),
        ('  simulator CPU', '31.0 % of one core', '<= 30 %', False),
        ('agreement over 0.3 s', '7.5e-03 of peak |y|', '(info)', None)]


def test_what_is_printed_is_read_back_with_targets_and_verdicts():
    printed = 'sled_ros benchmark, domain 3, loopback only\n\n' + format_figures(ROWS)
    assert parse_figures(printed) == [
        ('time_scale 1, 1 kHz: samples received', '27433 of 27433 (100.00 %)', 'all', 'met'),
        ('simulator CPU', '31.0 % of one core', '<= 30 %', 'MISSED'),
        ('agreement over 0.3 s', '7.5e-03 of peak |y|', '(info)', ''),
    ]


def test_the_markdown_table_escapes_the_cells():
    table = markdown([('sim_speed', *parse_figures(format_figures(ROWS))[2])]).splitlines()
    assert table[2] == '| sim_speed | agreement over 0.3 s | 7.5e-03 of peak \\|y\\| | (info) |  |'
    assert all(line.count('|') - line.count('\\|') == 6 for line in table)


def test_every_benchmark_prints_its_figures_that_way():
    for bench in BENCH.glob('*.py'):
        if bench.name != 'run_all.py':
            assert 'print_figures(rows)' in bench.read_text(), bench.name
