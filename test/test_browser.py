"""
The browser tests (test/browser_view.py) in a network namespace whose only interface is lo.

Headless Chromium, whatever its flags, makes an IPv6 reachability probe (a UDP connect() to
2001:4860:4860::8888), after which the kernel sent one IPv6 neighbour solicitation out of
eth0. So a pytest of browser_view.py runs here in a fresh namespace (``unshare --net``, then
``ip link set lo up``), and with it everything it starts: mock_hardware, fk_node, ik_node,
the view's server and Chromium. No packet of theirs can leave the machine: there is no
interface to leave by (that probe now fails with ENETUNREACH and sends nothing). DDS with the
project's ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST discovers over lo's unicast (lo has no
multicast; none is needed), and nothing outside the namespace can discover what runs in it.
The filesystem is the same, so the screenshot lands in log/test_view.png as before.

Meanwhile tcpdump on the host's interfaces (as in test/test_confinement.py) counts what
leaves that this test could have caused: DDS on its domain's RTPS ports, and Chromium's probe
(packet_capture.ours_filter); none may. The host's other traffic (another program's DNS
lookups, say) is only counted for the figures. Where tcpdump is missing (CI installs it) or
this is not root (capturing needs CAP_NET_RAW on the host), the namespace alone keeps the
packets in and the figures say the capture did not run.

As root the namespace is a plain ``unshare --net``; as another user it is made in a user
namespace of its own (``unshare --net --map-root-user``), where the kernel allows that; where
it does not, this test is skipped with the kernel's reason. It needs Chromium (Debian's
package ``chromium``, which .ci/run and tools/bootstrap.sh install when root): without it
this test fails, naming what is missing.
"""

import os
import shutil
import subprocess
import sys
import time

from arm_kinematics.ros.child import Child
from browser_view import chromium_executable, SCREENSHOT
from packet_capture import Capture, DDS_FILTER, host_interfaces, ours_filter
import pytest
from ros_harness import DEADLINE_S, REPO

# Real nodes over DDS, a browser: long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]

# A new network namespace with lo up; the command after it runs there. If unshare dies (this
# process dying kills it: Child), the kernel kills what it started (--kill-child). Without
# root, in a new user namespace where this user is root (the namespace's, not the host's).
UNPRIVILEGED = () if os.geteuid() == 0 else ('--map-root-user',)
IN_NAMESPACE = ('unshare', '--net', *UNPRIVILEGED, '--kill-child', '--', 'sh', '-c',
                'ip link set lo up && exec "$@"', 'sh')
INNER = (sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-rs',
         str(REPO / 'test' / 'browser_view.py'))
# The browser tests take about 25 s here.
INNER_TIMEOUT_S = 600.0


def loopback_only_namespace() -> None:
    """
    Fail, naming what is missing, unless a namespace with only lo (up) can be made here.

    Skip instead where this is not root and the kernel refuses the user namespace (not a
    fault of the project; the test did not run and says why).
    """
    for tool, package in (('unshare', 'util-linux'), ('ip', 'iproute2')):
        if shutil.which(tool) is None:
            pytest.fail(f'{tool} not found: the browser tests need it for their network '
                        f'namespace (Debian: apt-get install {package})', pytrace=False)
    probe = subprocess.run([*IN_NAMESPACE, 'ip', '-o', 'link'], capture_output=True,
                           text=True, timeout=DEADLINE_S)
    if probe.returncode and UNPRIVILEGED:
        pytest.skip('not root, and the kernel refuses an unprivileged network namespace '
                    f'(unshare --net --map-root-user): {probe.stderr.strip()}')
    if probe.returncode:
        pytest.fail(f'cannot make a network namespace for the browser tests (unshare --net, '
                    f'ip link set lo up): {probe.stderr.strip()}', pytrace=False)
    links = [line.split(':')[1].strip() for line in probe.stdout.splitlines()]
    assert links == ['lo'] and 'UP' in probe.stdout, probe.stdout


def capture_unavailable() -> str:
    """Why the host's interfaces cannot be captured here ('' when they can)."""
    if shutil.which('tcpdump') is None:
        return 'tcpdump is not installed (CI installs it: apt-get install tcpdump)'
    if os.geteuid() != 0:
        return ("capturing on the host's interfaces needs root (CAP_NET_RAW there; a user "
                'namespace gives it only inside); this is not root')
    return ''


@pytest.fixture(scope='module')
def browser_run(tmp_path_factory):
    """Run browser_view.py in the namespace, captured on the host where possible, once."""
    chromium_executable()
    loopback_only_namespace()
    up, _ = host_interfaces()
    directory = tmp_path_factory.mktemp('capture')
    capture = None if capture_unavailable() else Capture(up, directory)
    started = time.time()
    inner = Child([*IN_NAMESPACE, *INNER], label='browser_view')
    try:
        finished = inner.wait(INNER_TIMEOUT_S)
        inner.stop()
        run = {'up': up, 'capture': capture, 'started': started, 'finished': finished,
               'seconds': time.time() - started, 'returncode': inner.returncode,
               'output': inner.stdout() + inner.stderr()}
    finally:
        inner.close()
        if capture is not None:
            capture.stop()
    return run


def test_the_browser_tests_pass_in_a_namespace_with_only_loopback(browser_run, capsys):
    output, started = browser_run['output'], browser_run['started']
    assert browser_run['finished'], \
        f'the browser tests did not finish in {INNER_TIMEOUT_S:.0f} s:\n{output}'
    assert browser_run['returncode'] == 0, \
        f'the browser tests failed (in their namespace):\n{output}'
    summary = output.strip().splitlines()[-1]
    assert 'passed' in summary and 'skipped' not in summary, output
    assert SCREENSHOT.is_file() and SCREENSHOT.stat().st_mtime >= started, \
        f'no new {SCREENSHOT.relative_to(REPO)}'
    figures = [line.strip() for line in output.splitlines() if line.startswith('  view:')]
    with capsys.disabled():
        print(f'\n[browser] {summary.strip("= ")} in a namespace with only lo'
              f'{" (a user namespace: not root)" if UNPRIVILEGED else ""}, '
              f'{browser_run["seconds"]:.0f} s; {"; ".join(figures)}')


def test_nothing_the_browser_tests_caused_left_by_the_hosts_interfaces(browser_run, capsys):
    """Counted: DDS of this run's domain, Chromium's probe; the host's other traffic is not."""
    capture, up = browser_run['capture'], browser_run['up']
    if capture is None:
        pytest.skip(f'not captured: {capture_unavailable()}')
    domain = int(os.environ['ROS_DOMAIN_ID'])
    left = {i: capture.packets(i, ours_filter(domain)) for i in up}
    kind = sum(len(capture.packets(i, DDS_FILTER)) for i in up)
    every = sum(len(capture.packets(i)) for i in up)
    with capsys.disabled():
        print(f'\n[browser] outbound on {", ".join(up) or "no interface"} meanwhile: the '
              f"test's (DDS of domain {domain}, Chromium's probe) "
              f"{sum(map(len, left.values()))}; the host's others of DDS kind {kind}, of any "
              f'kind {every}')
    assert all(not found for found in left.values()), left
