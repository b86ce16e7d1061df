"""Every console script is installed where `ros2 run` looks for it, and answers --help.

`ros2 run <pkg> <exe>` finds the package prefix as the first entry of AMENT_PREFIX_PATH holding
the ament index resource share/ament_index/resource_index/packages/<pkg>, then runs
<prefix>/lib/<pkg>/<exe>.  This test resolves every console script declared in the packages'
setup.py files exactly that way.
"""
import ast
import os
import pathlib
import subprocess
import xml.etree.ElementTree as ET

import pytest

SRC = pathlib.Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src'
PYTHON_PACKAGES = ('sct_core', 'sct_sim', 'sct_learner')


def console_scripts(package):
    """Names of the console scripts declared in a package's setup.py (read, not executed)."""
    tree = ast.parse((SRC / package / 'setup.py').read_text())
    names = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values):
                if isinstance(key, ast.Constant) and key.value == 'console_scripts':
                    names += [ast.literal_eval(e).split('=')[0].strip() for e in value.elts]
    return names


def ros2_run_path(package, exe):
    """The file `ros2 run package exe` would execute, or None."""
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        marker = pathlib.Path(prefix, 'share', 'ament_index', 'resource_index', 'packages', package)
        if marker.is_file():
            candidate = pathlib.Path(prefix, 'lib', package, exe)
            return candidate if candidate.is_file() and os.access(candidate, os.X_OK) else None
    return None


ALL = [(pkg, exe) for pkg in PYTHON_PACKAGES for exe in console_scripts(pkg)]


@pytest.mark.parametrize('package', ('sct_msgs',) + PYTHON_PACKAGES)
def test_package_is_a_genuine_ament_package(package):
    root = ET.parse(SRC / package / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == package
    build_type = root.find('export/build_type').text
    assert build_type == ('ament_cmake' if package == 'sct_msgs' else 'ament_python')
    if build_type == 'ament_python':
        assert (SRC / package / 'resource' / package).is_file()
        cfg = (SRC / package / 'setup.cfg').read_text()
        assert f'script_dir=$base/lib/{package}' in cfg


@pytest.mark.parametrize('package', ('sct_msgs',) + PYTHON_PACKAGES)
def test_package_is_in_the_ament_index(package):
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
                if pathlib.Path(p, 'share/ament_index/resource_index/packages', package).is_file()]
    assert prefixes, f'{package} is not on AMENT_PREFIX_PATH: source tools/env.sh after make setup'


def test_every_package_declares_executables():
    missing = [pkg for pkg in PYTHON_PACKAGES if not console_scripts(pkg)]
    assert not missing, f'packages without console scripts: {missing}'


@pytest.mark.parametrize('package,exe', ALL, ids=[f'{p}/{e}' for p, e in ALL])
def test_executable_found_like_ros2_run_and_help_exits_0(package, exe):
    path = ros2_run_path(package, exe)
    assert path is not None, f'ros2 run {package} {exe}: no executable lib/{package}/{exe}'
    done = subprocess.run([str(path), '--help'], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'usage' in (done.stdout + done.stderr).lower()
