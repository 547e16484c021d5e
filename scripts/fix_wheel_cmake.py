"""Repair the CMake exports of the PyPI ROS 2 Jazzy wheels inside one venv.

The wheels were built in a container whose Python lived in /opt/python/cp311-cp311; their exported
CMake targets (e.g. ``std_msgs::std_msgs__rosidl_generator_py``) still name that container's Python
and numpy include folders, which makes every downstream interface package fail to configure. This
rewrites those paths to this venv's own, only inside the given venv. Safe to run repeatedly.
"""

import pathlib
import re
import sys
import sysconfig

import numpy

_CONTAINER_PYTHON = re.compile(r'/opt/python/cp3\d+-cp3\d+')


def fix(venv: pathlib.Path) -> int:
    python_include = sysconfig.get_paths()['include']
    numpy_include = numpy.get_include()
    replacements = [
        (re.compile(_CONTAINER_PYTHON.pattern
                    + r'/lib/python3\.\d+/site-packages/numpy/_core/include'), numpy_include),
        (re.compile(_CONTAINER_PYTHON.pattern + r'/include/python3\.\d+'), python_include),
    ]
    changed = 0
    for path in sorted((venv / 'share').rglob('*.cmake')):
        text = path.read_text()
        if '/opt/python/' not in text:
            continue
        for pattern, value in replacements:
            text = pattern.sub(value, text)
        path.write_text(text)
        changed += 1
    return changed


def main() -> None:
    if len(sys.argv) != 2:
        sys.exit('usage: fix_wheel_cmake.py VENV')
    venv = pathlib.Path(sys.argv[1]).resolve()
    if not (venv / 'share').is_dir():
        sys.exit(f'fix_wheel_cmake: {venv}/share does not exist; '
                 f'is {venv} a venv with the ROS wheels?')
    print(f'setup: repaired build-container paths in {fix(venv)} CMake export files')


if __name__ == '__main__':
    main()
