"""The rooms of the package (README, Layout): each imports only the rooms below it, the physics,
the analysis and the wire format import no ROS, and every module's first line says what it holds."""

import ast

import pytest

from helpers import REPO

PACKAGE = REPO / 'sled_ros'
# bottom first; a room may import its own and those before it
ROOMS = ['interrupt', 'model', 'outputs', 'telemetry', 'bag', 'analysis', 'warmup', 'exchange', 'engine', 'runs', 'grids', 'perturbations', 'ensembles', 'identify', 'analyses', 'api', 'ros_env', 'progress', 'nodes', 'testing', 'demo', 'play',
         'cli']
NO_ROS = {'interrupt', 'model', 'outputs', 'telemetry', 'bag', 'analysis', 'warmup', 'exchange', 'engine', 'runs', 'grids', 'perturbations', 'ensembles', 'identify', 'analyses', 'api'}
MODULES = sorted(p for p in PACKAGE.rglob('*.py') if '__pycache__' not in p.parts)


def room_of(path) -> str:
    parts = path.relative_to(PACKAGE).with_suffix('').parts
    return parts[0]


def imports(path) -> set[str]:
    """The absolute names of the modules `path` imports, at any depth of the file."""
    package = path.relative_to(REPO).parent.parts  # ('sled_ros', 'model') for sled_ros/model/units.py
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else ()
            module = '.'.join((*base, *(node.module.split('.') if node.module else ())))
            out.add(module)
            if not node.module:  # from . import a, b
                out.update(f'{module}.{alias.name}' for alias in node.names)
    return out


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_a_module_imports_only_its_own_room_and_the_rooms_below(path):
    room = room_of(path)
    for name in imports(path):
        parts = name.split('.')
        if parts[0] != 'sled_ros' or len(parts) == 1 or parts[1] == '__version__':
            continue
        target = parts[1]
        if room == '__init__':  # the package's face: the library, when first asked for
            assert target == 'api', name
        elif room == 'bench_lines':  # the benchmarks' line format stands alone
            assert False, name
        else:
            assert ROOMS.index(target) <= ROOMS.index(room), f'{room} imports {name}'


@pytest.mark.parametrize('path', [p for p in MODULES if room_of(p) in NO_ROS],
                         ids=lambda p: str(p.relative_to(PACKAGE)))
def test_the_core_imports_no_ros(path):
    for name in imports(path):
        assert not name.startswith(('rclpy', 'rcl_interfaces', 'std_msgs', 'sensor_msgs', 'nav_msgs')), name


@pytest.mark.parametrize('path', MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_every_module_says_what_it_holds_on_its_first_line(path):
    docstring = ast.get_docstring(ast.parse(path.read_text()))
    assert docstring, path
    assert len(docstring.splitlines()[0]) > 20, path


def test_the_command_line_parser_loads_no_numerics():
    """`sled --help` and every command's argument parsing import neither numpy nor ROS: the
    work a command needs is imported when it runs."""
    import subprocess
    import sys
    code = ('import sys, sled_ros.cli; sled_ros.cli.build_parser(); '
            'print(sorted(m for m in ("numpy", "scipy", "rclpy", "matplotlib", "numba") if m in sys.modules))')
    loaded = subprocess.run([sys.executable, '-P', '-c', code], capture_output=True, text=True, timeout=60, check=True)
    assert loaded.stdout.strip() == '[]'


def test_no_function_of_the_package_face_is_also_one_of_its_modules():
    import sled_ros
    modules = {p.stem for p in PACKAGE.glob('*.py')} | {p.name for p in PACKAGE.iterdir() if p.is_dir()}
    assert set(sled_ros.__all__) & modules == set()


def test_the_engine_is_the_only_room_that_runs_processes_or_a_cluster():
    for path in MODULES:
        found = {name for name in imports(path) if name.split('.')[0] in ('concurrent', 'distributed', 'multiprocessing')}
        assert not found or room_of(path) == 'engine', f'{path.relative_to(PACKAGE)} imports {sorted(found)}'


def test_the_identification_has_a_room_for_each_of_its_jobs():
    """The window model, the starts, the intervals, the rails, the result, the plot's data and a
    bag's identification each in a module of their own, none holding another's (issue 33, item
    22; issue 45)."""
    rooms = {p.stem for p in (PACKAGE / 'identify').glob('*.py')}
    assert rooms == {'__init__', 'windows', 'starts', 'intervals', 'rails', 'result', 'plot_data', 'of_bag'}


def test_no_module_is_over_450_lines_but_the_equations_of_motion():
    """A module over 450 lines holds two jobs (issue 45); the equations of motion are one."""
    long = {str(p.relative_to(PACKAGE)): n for p in MODULES if (n := len(p.read_text().splitlines())) > 450}
    assert long == {'model/dynamics.py': long.get('model/dynamics.py')}


def test_no_function_of_the_command_line_is_over_60_lines():
    for path in (PACKAGE / 'cli').glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef):
                assert node.end_lineno - node.lineno < 60, f'{path.name}: {node.name}'


def test_the_library_face_is_a_docstring_and_one_call_each():
    """Each function of api.py: its docstring, the imports of its body's room, one return."""
    tree = ast.parse((PACKAGE / 'api.py').read_text())
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            body = node.body[1:] if ast.get_docstring(node) else node.body
            assert [type(s) for s in body if not isinstance(s, ast.ImportFrom)] == [ast.Return], node.name
            assert isinstance(body[-1].value, ast.Call), node.name
