"""Test-session set-up, run before any test module (and so before rclpy) is imported."""

import fcntl
import os
import sys
import tempfile

import pytest

# The test modules that run alone, after the others (make test's second pytest): they measure
# load or timing (test_load), stop processes (test_stop) or watch the host's network
# (test_confinement, test_browser), so nothing else may run beside them. (test_sysid_node runs
# on the workers since its experiments hold beside load: its sysid_node took 1 kHz of joint
# states one executor callback each and, behind on a busy machine, dropped them in bursts,
# which unbalanced the velocity runs of the experiments and their torque steps; it now takes a
# backlog in one callback.) conftest marks them ``serial``; make test runs ``--part parallel``
# on pytest-xdist workers, then ``--part serial`` (an option, not -m, so that PYTEST_ARGS may
# select with -m as well).
SERIAL_MODULES = frozenset({'test_load.py', 'test_stop.py', 'test_confinement.py',
                            'test_browser.py'})
# ROS domain ids of the tests: a block per pytest session, the session's own id first, then one
# per xdist worker (gw0 takes base + 1, ...). Blocks are claimed with flock on a file in the
# temporary directory (/tmp) held for the session, so concurrent runs on one machine never
# share a domain; 42 (the default of tools/env.sh) and the benches' 100-229 are in none.
DOMAIN_BLOCK = 8
DOMAIN_BLOCKS = (10, 18, 26, 34, 43, 51, 59, 67, 75, 83, 91)
MAX_WORKERS = DOMAIN_BLOCK - 1
DOMAIN_LOCK = os.path.join(tempfile.gettempdir(), 'arm_kinematics_test_domains_{}.lock')
BASE_VARIABLE = 'ARM_KINEMATICS_TEST_DOMAIN_ID'
_held_lock = None        # the claimed block's lock file, open for the whole session


def _claim_domain_block() -> int:
    """Return the first id of a block no other session holds, and hold it until we exit."""
    global _held_lock
    for base in DOMAIN_BLOCKS:
        path = DOMAIN_LOCK.format(base)
        try:
            try:        # another user's file (sticky /tmp refuses O_CREAT on it): open it only
                descriptor = os.open(path, os.O_RDONLY)
            except FileNotFoundError:
                descriptor = os.open(path, os.O_RDONLY | os.O_CREAT, 0o644)
        except OSError:
            continue
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(descriptor)
            continue
        _held_lock = descriptor
        return base
    raise RuntimeError(f'every ROS domain block of the tests ({DOMAIN_BLOCKS}) is held by '
                       f'another test session; set {BASE_VARIABLE} to choose one')


def _domain_id() -> int:
    """Return our ROS domain: the session's block, plus 1 + the xdist worker's number."""
    if not os.environ.get(BASE_VARIABLE):
        # The first process of a session (pytest's, or xdist's controller): the workers and
        # every child (the browser test's inner pytest too) inherit the block from it.
        os.environ[BASE_VARIABLE] = str(_claim_domain_block())
    base = int(os.environ[BASE_VARIABLE])
    worker = os.environ.get('PYTEST_XDIST_WORKER', '')     # 'gw0', 'gw1', ... under xdist
    if not worker:
        return base
    number = int(worker.removeprefix('gw'))
    if number >= MAX_WORKERS:
        raise RuntimeError(f'xdist worker {worker}: at most {MAX_WORKERS} workers have a ROS '
                           'domain of their own (pytest -n)')
    return base + 1 + number


# A ROS domain of this process's own, so parallel runs and workers do not see each other's
# nodes; discovery never leaves localhost.
os.environ['ROS_DOMAIN_ID'] = str(_domain_id())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

# The node tests host mock_hardware (at 10x real time) and sysid_node in this one process, so
# the executor's thread is often CPU-bound. sysid_node fits in worker threads, and each numpy
# call there gives up the GIL and then waits up to the switch interval (5 ms by default) to get
# it back: a fit of 0.1 s of CPU took 5 s (a sysid/fit call timed out) and a 3 s test 40-80 s.
# Every node runs in a process of its own outside the tests, its executor mostly idle in rcl.
sys.setswitchinterval(0.0005)


@pytest.fixture
def ros():
    """Yield a private ROS session (context, probe node ``ros.node``, executor), then close it."""
    from arm_kinematics.ros.session import RosSession

    session = RosSession('test_probe')
    yield session
    session.close()


@pytest.fixture
def children():
    """Start child processes through this list; each is killed at the end, pass or fail."""
    started: list = []
    yield started
    for child in started:
        child.close()


def pytest_addoption(parser):
    parser.addoption('--part', choices=('all', 'parallel', 'serial'), default='all',
                     help='run only the tests that may run in parallel, or only the serial '
                          'ones (SERIAL_MODULES), or all (the default)')


def pytest_collection_modifyitems(config, items):
    """Mark the tests of SERIAL_MODULES ``serial``; keep only those of ``--part``."""
    for item in items:
        if item.path.name in SERIAL_MODULES:
            item.add_marker(pytest.mark.serial)
    part = config.getoption('part')
    if part == 'all':
        return
    keep, dropped = [], []
    for item in items:
        serial = item.path.name in SERIAL_MODULES
        (keep if serial == (part == 'serial') else dropped).append(item)
    if dropped:
        config.hook.pytest_deselected(items=dropped)
        items[:] = keep
