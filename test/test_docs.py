"""The README says what the code does."""

import re

from conftest import REPO
from sled_ros.model.parameters import markdown_table

README = (REPO / 'README.md').read_text()


def test_readme_parameter_table_is_the_parameter_schema():
    table = re.search(r'<!-- parameters:begin -->\n(.*)\n<!-- parameters:end -->', README, re.S).group(1)
    assert table == markdown_table(), 'regenerate the table: sled_ros.model.parameters.markdown_table()'


def test_readme_has_the_two_setup_commands_and_ci_runs_the_test_one():
    assert 'scripts/bootstrap && .venv/bin/sled demo' in README
    assert 'scripts/bootstrap && scripts/test' in README
    ci = (REPO / '.ci' / 'run').read_text()
    assert 'scripts/bootstrap' in ci and 'scripts/test' in ci
