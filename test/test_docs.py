"""The documents say what the code does: the parameter table, the topics, the commands and
the nodes' parameters are those of the code, and nothing points outside the repository."""

import re

import pytest

from helpers import REPO, repository_files
from sled_ros.model.parameters import markdown_table
from sled_ros.telemetry import topics

README = (REPO / 'README.md').read_text()
DOCS = {path.name: path.read_text() for path in (REPO / 'docs').glob('*.md')}
INTERFACE = DOCS['interface.md']


def test_the_parameter_table_of_the_interface_is_the_parameter_schema():
    table = re.search(r'<!-- parameters:begin -->\n(.*)\n<!-- parameters:end -->', INTERFACE, re.S).group(1)
    assert table == markdown_table(), 'regenerate the table: sled_ros.model.parameters.markdown_table()'


def test_readme_has_the_two_setup_commands():
    assert 'scripts/bootstrap && .venv/bin/sled demo' in README
    assert 'scripts/bootstrap && scripts/test' in README


@pytest.fixture
def bootstrap_with_a_stand_in_python(tmp_path):
    """scripts/bootstrap run over a stand-in .venv/bin/python that only says what it was asked
    (nothing is installed): its output, the stand-in's lines among the script's."""
    import shutil
    import subprocess
    (tmp_path / 'scripts').mkdir()
    shutil.copy(REPO / 'scripts' / 'bootstrap', tmp_path / 'scripts' / 'bootstrap')
    python = tmp_path / '.venv' / 'bin' / 'python'
    python.parent.mkdir(parents=True)
    python.write_text('#!/bin/sh\necho "stand-in: $*"\n'
                      'case "$*" in *pip*) echo "Requirement already satisfied: numpy";; esac\n')
    python.chmod(0o755)
    done = subprocess.run([tmp_path / 'scripts' / 'bootstrap'], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return done.stdout.splitlines()


def test_bootstrap_announces_each_step_before_it_runs(bootstrap_with_a_stand_in_python):
    lines = bootstrap_with_a_stand_in_python
    announced = [i for i, line in enumerate(lines) if line.startswith('bootstrap: [')]
    ran = [i for i, line in enumerate(lines) if line.startswith('stand-in:')]
    assert len(announced) == 5 and all(a < r for a, r in zip(announced[1:], ran)), lines


def test_bootstrap_shows_pips_progress(bootstrap_with_a_stand_in_python):
    pip = [line for line in bootstrap_with_a_stand_in_python if line.startswith('stand-in: -m pip')]
    assert pip and not [line for line in pip if '--quiet' in line or ' -q ' in line]


def test_bootstrap_leaves_out_what_is_there_already(bootstrap_with_a_stand_in_python):
    assert not [line for line in bootstrap_with_a_stand_in_python if line.startswith('Requirement already')]


def test_ci_runs_the_readme_test_command():
    ci = (REPO / '.ci' / 'run').read_text()
    assert 'scripts/bootstrap' in ci
    assert 'scripts/test' in ci


def test_readme_links_every_document():
    for name in DOCS:
        assert f'(docs/{name})' in README, name


def test_readme_is_read_in_five_minutes():
    assert len(README.splitlines()) <= 160


@pytest.mark.parametrize('name', sorted(DOCS) + ['README.md'])
def test_every_relative_link_of_a_document_resolves(name):
    text = README if name == 'README.md' else DOCS[name]
    base = REPO if name == 'README.md' else REPO / 'docs'
    for target in re.findall(r'\]\(([^)#:]+)(?:#[^)]*)?\)', text):
        assert (base / target).exists(), target


def test_nothing_in_the_repository_points_outside_it():
    outside = '..' + '/shared'  # the project's steering folder beside the clone (split: this file may not say it)
    for name in repository_files():
        path = REPO / name
        if path.suffix in ('.py', '.md', '.yaml', '.xml', '.json', '.cfg', '.txt') or path.parent.name in ('scripts', '.ci'):
            assert outside not in path.read_text(errors='replace'), name


@pytest.mark.parametrize('topic', sorted(dict(topics.TOPIC_TYPES)))
def test_the_interface_names_every_topic_with_its_type(topic):
    assert f'`{topic}`' in INTERFACE
    assert topics.TOPIC_TYPES[topic] in INTERFACE


def test_the_interface_names_the_station_topics():
    assert f'`{topics.IMU_PREFIX}<station>`' in INTERFACE or f'{topics.IMU_PREFIX}&lt;station&gt;' in INTERFACE


def commands() -> dict:
    """Every `sled` command's parser (argparse keeps them only here)."""
    from sled_ros.cli import build_parser
    return build_parser()._subparsers._group_actions[0].choices


@pytest.mark.parametrize('command', sorted(commands()))
def test_the_interface_gives_every_option_of_every_command(command):
    sub = commands()[command]
    assert f'### sled {command}' in INTERFACE
    section = INTERFACE.split(f'### sled {command}', 1)[1].split('\n### ', 1)[0]
    for action in sub._actions:
        for option in action.option_strings:
            if option not in ('-h', '--help'):
                assert option in section, f'sled {command} {option}'


DECLARED = re.compile(r"declare_parameter\(\s*'([a-z_]+)'")
NODE_MODULES = sorted(p for p in (REPO / 'sled_ros' / 'nodes').glob('*.py') if 'self.declare_parameter(' in p.read_text())


def declared_by(module) -> list[str]:
    """The parameters a node module declares: by name, or from the simulator's table."""
    names = DECLARED.findall(module.read_text())
    if module.stem == 'simulator':
        from sled_ros.nodes.simulator_run import SIMULATOR_PARAMETERS
        names += [row[0] for row in SIMULATOR_PARAMETERS]
    return names


@pytest.mark.parametrize('module', NODE_MODULES, ids=lambda p: p.stem)
def test_the_interface_gives_every_parameter_each_node_declares_in_its_section(module):
    declared = declared_by(module)
    assert declared, module.stem
    assert f'### sled_{module.stem}\n' in INTERFACE
    section = INTERFACE.split(f'### sled_{module.stem}\n', 1)[1].split('\n### ', 1)[0]
    for name in declared:
        assert f'`{name}`' in section, f'{module.stem}: {name}'


def readme_output_lines():
    """The README's example of the main job's output, less what names a run or is left out."""
    section = README.split('## What the main job prints', 1)[1]
    block = next(p for p in section.split('\n\n') if p.startswith('    '))
    lines = [line[4:] for line in block.splitlines()]
    return [line for line in lines if '...' not in line and 'run_2' not in line and not line.startswith('sled demo:')]


def test_the_readme_shows_what_the_main_jobs_report_prints_now(tmp_path):
    from helpers import REFERENCE, sled
    assert sled('run', '--config', REFERENCE, '--out', tmp_path / 'b').returncode == 0
    report = sled('analyze', tmp_path / 'b', '--ensemble', 64)  # the demo's report: the same run, 64 runs beside
    assert report.returncode == 0, report.stderr
    printed = report.stdout.splitlines()
    for line in readme_output_lines():
        assert line in printed, line
