"""The configuration: parameter files, defaults, validation with reasons."""

import json
import math

import pytest
import yaml

import sled_ros
from helpers import MONORAIL, REFERENCE, sled, write_params
from sled_ros.model.parameters import ConfigError, names, check_consistency, check_value, defaults, resolve
from sled_ros.model.parameter_files import load_config, read_parameter_file, to_parameter_yaml


def test_reference_file_lists_every_parameter_at_its_default():
    listed = read_parameter_file(REFERENCE, 'sled_params')
    assert set(listed) == set(names(defaults()))
    cfg = load_config(REFERENCE)
    for name, value in defaults().items():  # exactly: the rough-rail run is chaotic, 1e-8 gives another run
        assert cfg[name] == value, name


def test_reference_is_the_fig11_configuration(reference_cfg):
    lb_per_ft = 14.593903
    assert reference_cfg['slipper.front.stiffness'] == pytest.approx(1e5 * lb_per_ft, rel=1e-6)
    assert reference_cfg['slipper.rear.stiffness'] == pytest.approx(2e5 * lb_per_ft, rel=1e-6)
    assert reference_cfg['slipper.play_inner'] == pytest.approx(0.0026 * 0.3048)
    assert (reference_cfg['aero.c_y_beta'], reference_cfg['aero.c_n_beta'], reference_cfg['aero.c_n_r']) == (0.5, -0.075, -0.0914)


def test_monorail_file_overrides_only_what_it_lists():
    cfg = load_config(MONORAIL)
    assert cfg['profile.u0'] == cfg['profile.u_max'] == 340.0
    assert cfg['vertical.contact.stiffness'] == 197600.0
    assert cfg['slipper.front.stiffness'] == defaults()['slipper.front.stiffness']


def test_parameter_yaml_round_trips(tmp_path):
    cfg = resolve({'slipper.play_inner': 1e-3, 'rail.seed': 7})
    path = tmp_path / 'p.yaml'
    path.write_text(to_parameter_yaml(cfg))
    assert load_config(path) == cfg


def test_wildcard_section_and_node_section_merge(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'aero': {'rho': 1.1}, 'slipper.play_inner': 1e-3}},
                                    'sled_params': {'ros__parameters': {'slipper': {'play_inner': 2e-3}}}}))
    cfg = load_config(path)
    assert cfg['aero.rho'] == 1.1
    assert cfg['slipper.play_inner'] == 2e-3


def test_a_section_for_the_node_in_any_namespace_is_read_as_rcl_reads_it(tmp_path):
    """`/**/sled_params` configures sled_params in every namespace (a namespaced suite's file)."""
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump({'/**/sled_params': {'ros__parameters': {'slipper': {'play_inner': 2e-3}}}}))
    assert load_config(path)['slipper.play_inner'] == 2e-3


@pytest.mark.parametrize('value, fragment', [
    (float('nan'), 'not a finite number'), (math.inf, 'not a finite number'), (-math.inf, 'not a finite number'),
    (-1e-3, 'out of range'), (1e300, 'out of range'), ('soft', 'expected a number'), (True, 'expected a number'),
])
def test_bad_values_are_refused_with_a_reason(value, fragment):
    assert fragment in check_value('slipper.play_inner', value)


def test_zero_is_refused_where_it_is_invalid():
    assert 'out of range' in check_value('slipper.front.stiffness', 0.0)
    assert 'out of range' in check_value('lateral.mass', 0)
    assert check_value('slipper.play_inner', 0.0) is None  # zero play is a valid sled


def test_integers_are_accepted_for_floats_but_not_the_reverse():
    assert check_value('lateral.mass', 500) is None
    assert 'expected an integer' in check_value('rail.seed', 1.5)
    assert 'unknown parameter' in check_value('slipper.play', 1e-3)


def test_inconsistent_combinations_are_named():
    cfg = defaults()
    cfg.update({'profile.u_max': 50.0})
    assert any('u_max' in r for r in check_consistency(cfg))
    cfg = defaults()
    cfg.update({'vertical.e1': 0.5})
    assert any('L1' in r for r in check_consistency(cfg))


@pytest.mark.parametrize('body, fragment', [
    ('', 'empty'),
    ('sled_params: [unclosed', 'invalid YAML'),
    ('sled_params:\n  ros__parameters:\n    slipper:\n      play: 1.0\n', "slipper.play: unknown parameter"),
    ('sled_params:\n  ros__parameters:\n    lateral:\n      mass: heavy\n', 'lateral.mass: expected a number'),
    ('sled_params:\n  ros__parameters:\n    aero:\n      rho: .nan\n', 'aero.rho: nan is not a finite number'),
    ('sled_params:\n  mass: 1\n', 'ros__parameters'),
    ('other:\n  x: 1\n', "unknown section 'other'"),
])
def test_bad_files_name_the_file_and_the_key(tmp_path, body, fragment):
    path = tmp_path / 'bad.yaml'
    path.write_text(body)
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(path) in str(err.value)
    assert fragment in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match='no such file'):
        load_config(tmp_path / 'nope.yaml')


def test_relative_profile_file_is_found_beside_the_parameter_file(tmp_path):
    (tmp_path / 'u.csv').write_text('t,u\n0,100\n1,100\n')
    cfg = load_config(write_params(tmp_path / 'p.yaml', '    profile:\n      file: u.csv\n'))
    assert cfg['profile.file'] == str(tmp_path / 'u.csv')


def test_a_named_profile_file_is_checked_again_once_it_changes(tmp_path):
    profile = tmp_path / 'profile.csv'
    profile.write_text('t,u\n0,100\n2,100\n1,100\n')  # not monotonic
    cfg = {**defaults(), 'profile.file': str(profile)}
    assert any('profile.file' in r for r in check_consistency(cfg))
    profile.write_text('t,u\n0,100\n1,100\n2,100\n3,100\n')  # mended
    assert check_consistency(cfg) == []
    profile.unlink()
    assert any('profile.file' in r for r in check_consistency(cfg))


@pytest.mark.parametrize('written, value', [('5e-05', 5e-05), ('4E-4', 4e-4), ('1.2e-3', 1.2e-3), ('.0008', 8e-4),
                                            ('+6e-4', 6e-4)])
def test_numbers_are_numbers_however_they_are_written(tmp_path, written, value):
    """As ROS's own parameter parser reads them; PyYAML's YAML 1.1 would keep 5e-05 a string."""
    path = write_params(tmp_path / 'p.yaml', f'    slipper:\n      play_inner: {written}\n      play_outer: {written}\n')
    assert load_config(path)['slipper.play_inner'] == value
    # on the command line too: the air density, which the modes depend on, written that way
    result = sled('modes', '--config', REFERENCE, '--json', '--set', f'aero.rho={written}')
    assert result.returncode == 0, result.stderr
    expected = sled_ros.modes(REFERENCE, overrides={'aero.rho': value})
    assert json.loads(result.stdout)['lateral']['coefficients'] == expected['lateral']['coefficients']


def test_strings_stay_strings():
    from sled_ros.model.parameter_files import load_yaml
    assert load_yaml('{a: 5e-05x, b: e5, c: "5e-05", d: 1e}') == {'a': '5e-05x', 'b': 'e5', 'c': '5e-05', 'd': '1e'}


def test_stations_are_listed_by_name_and_placed_by_their_own_parameters():
    cfg = resolve({'instruments.stations': ['nose', 'tail'], 'instruments.tail.x': -3.0})
    assert cfg['instruments.tail.x'] == -3.0
    assert cfg['instruments.tail.y'] == 0.0  # a coordinate not given: 0
    assert cfg['instruments.nose.x'] == 2.6  # the reference place of a known station
    with pytest.raises(ConfigError, match='instruments.tail.z'):
        resolve({'instruments.stations': ['tail'], 'instruments.tail.z': 80.0})
    with pytest.raises(ConfigError, match='unknown parameter'):
        resolve({'instruments.Tail.x': 1.0})
    assert 'tail:' in to_parameter_yaml(cfg)
    assert resolve({'instruments.stations': []})['instruments.stations'] == []
