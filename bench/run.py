"""
Run every benchmark module of bench/ and print its tables (``make bench``).

Each module listed in MODULES has a ``main()`` that measures and prints; add new benchmarks
(e.g. of the nodes) there. The repo's source tree comes first on the import path, so
``python bench/run.py`` measures the checked-out ``arm_kinematics``.
"""

import importlib
import pathlib
import sys

BENCH_DIR = pathlib.Path(__file__).resolve().parent
MODULES = ('kinematics_bench', 'nodes_bench', 'mock_bench', 'sysid_bench', 'view_bench',
           'pace_bench', 'motion_bench', 'tx40_bench')


def main() -> None:
    """Import and run each benchmark module in MODULES, in order."""
    # test/ for its references (test/reference.py), shared with the tests.
    sys.path[:0] = [str(BENCH_DIR), str(BENCH_DIR.parent), str(BENCH_DIR.parent / 'test')]
    for name in MODULES:
        importlib.import_module(name).main()
        print()


if __name__ == '__main__':
    main()
