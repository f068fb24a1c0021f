"""The offline command `sled`: run and modes, and how it refuses bad input."""

import json
import subprocess
import sys

import pytest
from rosbags.highlevel import AnyReader

from helpers import MONORAIL, REFERENCE, config_file, sled, write_params
from sled_ros.bag import Bag

ACCELERATING = {'profile.hold_s': 1.0, 'profile.u_max': 300.0}  # from u0, up to 300 m/s, 1 s there, down


def test_sled_help_prints_each_commands_summary_as_written():
    """argparse takes a bare % in a help text for a format directive (a dict's repr printed there)."""
    result = sled('--help')
    assert result.returncode == 0, result.stderr
    listing = ' '.join(result.stdout.split())
    assert "inside the ensemble's 95 % range or not srs a station's shock response spectrum" in listing


def parsers(parser):
    """A parser and every parser below it (commands, and their own commands: `sled bag info`)."""
    import argparse
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in action.choices.values():
                yield from parsers(sub)


def test_no_help_of_any_command_prints_a_python_object():
    from sled_ros.cli import build_parser
    helps = [parser.format_help() for parser in parsers(build_parser())]
    assert [text for text in helps if "'option_strings'" in text] == []


def test_run_writes_a_bag_and_reports_json(tmp_path):
    config = config_file(tmp_path, ACCELERATING)
    out = tmp_path / 'bag'
    result = sled('run', '--config', config, '--out', out, '--json')
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for key in ('bag', 'samples', 'sim_s', 'wall_s', 'realtime_factor', 'channels'):
        assert key in report
    assert report['bag'] == str(out)
    assert report['samples'] == round(report['sim_s'] * 1000)
    assert set(report['channels']) >= {'front_beam', 'rear_beam', 'front_left', 'yaw', 'front_vertical', 'pitch'}
    assert set(report['channels']['front_beam']) == {'dominant_hz', 'peak', 'rms'}
    with AnyReader([out]) as reader:  # a complete rosbag2 bag, by another reader
        counts = {c.topic: c.msgcount for c in reader.connections}
    n = report['samples']
    assert counts['/sled/slippers'] == counts['/sled/odom'] == counts['/sled/accel'] == counts['/clock'] == n
    assert counts['/sled/config'] == 1
    assert counts['/diagnostics'] >= 4
    assert Bag(out).topics['/sled/slippers'].count == n


def test_run_prints_a_summary_and_uses_the_files_simulator_section(tmp_path):
    result = sled('run', '--config', MONORAIL, '--out', tmp_path / 'bag')
    assert result.returncode == 0, result.stderr
    assert 'model vertical' in result.stdout
    assert 'x real time' in result.stdout
    assert 'front_vertical' in result.stdout
    assert 'front_beam' not in result.stdout


def test_run_default_output_is_under_bags(tmp_path):
    config = config_file(tmp_path, ACCELERATING)
    result = sled('run', '--config', config, '--json', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    bag = json.loads(result.stdout)['bag']
    assert bag.startswith('bags/short_')
    assert (tmp_path / bag / 'metadata.yaml').exists()


def test_modes_json_lists_the_lateral_and_vertical_modes():
    result = sled('modes', '--config', REFERENCE, '--speed', 152.4, '--json')
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    lateral = [m['frequency_hz'] for m in report['lateral']['modes']]
    vertical = [m['frequency_hz'] for m in report['vertical']['modes']]
    assert report['lateral']['stable'] is True
    assert lateral == sorted(lateral, reverse=True)
    assert vertical == sorted(vertical)
    assert len(vertical) == 4
    assert len(report['vertical']['modes'][0]['shape']) == 4


def test_modes_reports_the_unstable_case():
    result = sled('modes', '--config', REFERENCE, '--speed', 457.2, '--thrust', 18074 * 4.4482216,
                  '--set', 'slipper.front.stiffness=29187.8', '--set', 'slipper.rear.stiffness=58375.6',
                  '--set', 'aero.c_y_beta=1.0')
    assert result.returncode == 0, result.stderr
    assert 'UNSTABLE' in result.stdout
    assert 'A0' in result.stdout


@pytest.mark.parametrize('make_args, fragment', [
    (lambda d: ['run', '--config', d / 'missing.yaml'], 'no such file'),
    (lambda d: ['run', '--config', write_params(d / 'p.yaml', '    slipper:\n      play: 1.0\n')], 'slipper.play: unknown parameter'),
    (lambda d: ['run', '--config', write_params(d / 'p.yaml', '    aero:\n      rho: -1.0\n')], 'aero.rho: -1 kg/m^3 is out of range'),
    (lambda d: ['run', '--config', write_params(d / 'p.yaml', '    lateral:\n      mass: .inf\n')], 'not a finite number'),
    (lambda d: ['run', '--config', REFERENCE, '--set', 'slipper.play_inner=abc'], 'expected a number'),
    (lambda d: ['run', '--config', REFERENCE, '--set', 'nonsense'], 'expected NAME=VALUE'),
    (lambda d: ['run', '--config', REFERENCE, '--out', d], 'exists already'),
    (lambda d: ['run'], 'required: --config'),
    (lambda d: ['modes', '--config', REFERENCE, '--speed', 'fast'], 'invalid float value'),
    (lambda d: ['modes', '--config', REFERENCE, '--speed', 'nan'], 'speed must be from 0 to 3000 m/s'),
    (lambda d: ['fly'], 'invalid choice'),
])
def test_bad_input_gives_one_line_and_exit_status_2(tmp_path, make_args, fragment):
    result = sled(*make_args(tmp_path))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert fragment in lines[0], result.stderr
    assert 'Traceback' not in result.stderr
    assert result.stdout == ''


@pytest.mark.parametrize('args', [('bag', 'info', 'REF'), ('analyze', 'REF'), ('modes', '--config', str(REFERENCE))])
def test_a_reader_that_stops_early_ends_the_command_quietly(args):
    """`sled bag info BAG | head -1`: the command ends without a traceback when its reader goes."""
    from helpers import REPO
    argv = [str(REPO / 'bags' / 'reference') if a == 'REF' else a for a in args]
    proc = subprocess.Popen([sys.executable, '-m', 'sled_ros.cli', *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before the first line, as `head -0` would be
    _, err = proc.communicate(timeout=120)
    assert err == b'', err.decode()
    assert proc.returncode == 141  # 128 + SIGPIPE, as a shell reports a tool ended by the pipe
