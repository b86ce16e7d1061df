"""Repair the include paths baked into the ROS 2 Jazzy wheels' exported CMake targets.

The message packages on PyPI (builtin_interfaces, std_msgs, geometry_msgs, ...) were built in a
manylinux container, and their exported ``*__rosidl_generator_pyExport.cmake`` files name that
container's include directories::

    /opt/python/cp311-cp311/include/python3.11
    /opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include

CMake refuses an imported target whose INTERFACE_INCLUDE_DIRECTORIES do not exist, so building
any interface package that depends on them (our sct_msgs) fails at the generate step.  This
script rewrites those two paths to the Python headers and the numpy headers of the interpreter
that runs it.  It only touches files under the given prefix, reports every file it changed, and
is idempotent: a second run finds nothing to change.

Usage: python tools/fix_ros_wheel_cmake.py <prefix>   (normally the virtual environment)
"""
import pathlib
import re
import sys
import sysconfig

import numpy

# Any manylinux build interpreter path, not just cp311, so a wheel rebuilt on another
# interpreter is repaired the same way.
PY_INCLUDE = re.compile(r'/opt/python/cp3\d+-cp3\d+/include/python3\.\d+')
NUMPY_INCLUDE = re.compile(
    r'/opt/python/cp3\d+-cp3\d+/lib/python3\.\d+/site-packages/numpy/(?:_core|core)/include')


def main(argv):
    if len(argv) != 2:
        print(__doc__, file=sys.stderr)
        return 2
    prefix = pathlib.Path(argv[1])
    share = prefix / 'share'
    if not share.is_dir():
        print(f'fix_ros_wheel_cmake: {share} is not a directory; is {prefix} the venv?',
              file=sys.stderr)
        return 2
    py_include = sysconfig.get_paths()['include']
    np_include = numpy.get_include()
    for needed in (py_include, np_include):
        if not pathlib.Path(needed).is_dir():
            print(f'fix_ros_wheel_cmake: include directory {needed} does not exist',
                  file=sys.stderr)
            return 1
    changed = 0
    for path in sorted(share.glob('*/cmake/*.cmake')):
        text = path.read_text()
        new = NUMPY_INCLUDE.sub(np_include, text)
        new = PY_INCLUDE.sub(py_include, new)
        if new != text:
            path.write_text(new)
            changed += 1
            print(f'fix_ros_wheel_cmake: repaired include paths in {path.relative_to(prefix)}')
    print(f'fix_ros_wheel_cmake: {changed} file(s) repaired '
          f'(python headers {py_include}, numpy headers {np_include})')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
