"""
Point the ROS wheels' exported CMake files at this interpreter.

The ros-jazzy-* wheels were built under /opt/python/cp311-cp311 and their exported CMake
targets (``share/**/*.cmake``) name that builder's Python include directory and numpy include
directory. Rewriting exactly those two strings to this interpreter's own directories lets colcon
build rosidl interface packages against the wheels. Idempotent; writes only under the venv.
"""

import pathlib
import sys
import sysconfig

import numpy

BUILDER_PREFIX = '/opt/python/cp311-cp311'
BUILDER_PY_INCLUDE = BUILDER_PREFIX + '/include/python3.11'
BUILDER_NUMPY_INCLUDE = BUILDER_PREFIX + '/lib/python3.11/site-packages/numpy/_core/include'


def main() -> int:
    share = pathlib.Path(sys.prefix) / 'share'
    replacements = {
        BUILDER_NUMPY_INCLUDE: numpy.get_include(),
        BUILDER_PY_INCLUDE: sysconfig.get_paths()['include'],
    }
    changed = 0
    for path in share.rglob('*.cmake'):
        text = path.read_text()
        if BUILDER_PREFIX not in text:
            continue
        for old, new in replacements.items():
            text = text.replace(old, new)
        path.write_text(text)
        changed += 1
    print(f'fix_wheel_cmake: rewrote {changed} CMake file(s) under {share}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
