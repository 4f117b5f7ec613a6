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
leaves: none of the kinds DDS or Chromium's probe send may (where tcpdump is missing, CI
installs it, the namespace alone keeps the packets in and the figures say so). Needs root
for the namespace, and Chromium (Debian's package ``chromium``, which .ci/run and
tools/bootstrap.sh install when root): without them this test fails, naming what is missing.
"""

import os
import shutil
import subprocess
import sys
import time

from arm_kinematics.ros.child import Child
from browser_view import chromium_executable, SCREENSHOT
from packet_capture import Capture, DDS_FILTER, host_interfaces
import pytest
from ros_harness import DEADLINE_S, REPO

# Real nodes over DDS, a browser: long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]

# A new network namespace with lo up; the command after it runs there. If unshare dies (this
# process dying kills it: Child), the kernel kills what it started (--kill-child).
IN_NAMESPACE = ('unshare', '--net', '--kill-child', '--', 'sh', '-c',
                'ip link set lo up && exec "$@"', 'sh')
INNER = (sys.executable, '-m', 'pytest', '-q', '-p', 'no:cacheprovider', '-rs',
         str(REPO / 'test' / 'browser_view.py'))
# The browser tests take about 25 s here.
INNER_TIMEOUT_S = 600.0


def loopback_only_namespace() -> None:
    """Fail, naming what is missing, unless a namespace with only lo (up) can be made here."""
    if os.geteuid() != 0:
        pytest.fail('the browser tests run in a network namespace of their own (unshare '
                    f'--net), which needs root; this is uid {os.geteuid()}', pytrace=False)
    for tool, package in (('unshare', 'util-linux'), ('ip', 'iproute2')):
        if shutil.which(tool) is None:
            pytest.fail(f'{tool} not found: the browser tests need it for their network '
                        f'namespace (Debian: apt-get install {package})', pytrace=False)
    probe = subprocess.run([*IN_NAMESPACE, 'ip', '-o', 'link'], capture_output=True,
                           text=True, timeout=DEADLINE_S)
    if probe.returncode:
        pytest.fail(f'cannot make a network namespace for the browser tests (unshare --net, '
                    f'ip link set lo up): {probe.stderr.strip()}', pytrace=False)
    links = [line.split(':')[1].strip() for line in probe.stdout.splitlines()]
    assert links == ['lo'] and 'UP' in probe.stdout, probe.stdout


def test_the_browser_tests_pass_in_a_namespace_with_only_loopback(children, tmp_path, capsys):
    chromium_executable()
    loopback_only_namespace()
    up, _ = host_interfaces()
    capture = Capture(up, tmp_path) if shutil.which('tcpdump') else None
    started = time.time()
    try:
        inner = Child([*IN_NAMESPACE, *INNER], label='browser_view')
        children.append(inner)
        finished = inner.wait(INNER_TIMEOUT_S)
        inner.stop()
    finally:
        if capture is not None:
            capture.stop()
    seconds = time.time() - started
    output = inner.stdout() + inner.stderr()
    assert finished, f'the browser tests did not finish in {INNER_TIMEOUT_S:.0f} s:\n{output}'
    assert inner.returncode == 0, f'the browser tests failed (in their namespace):\n{output}'
    summary = output.strip().splitlines()[-1]
    assert 'passed' in summary and 'skipped' not in summary, output
    assert SCREENSHOT.is_file() and SCREENSHOT.stat().st_mtime >= started, \
        f'no new {SCREENSHOT.relative_to(REPO)}'
    if capture is None:
        packets = 'not captured (no tcpdump): none can leave a namespace with only lo'
        left = {}
    else:
        left = {i: capture.packets(i, DDS_FILTER) for i in up}
        every = sum(len(capture.packets(i)) for i in up)
        packets = (f'outbound on {", ".join(up) or "no interface"} meanwhile: DDS- or '
                   f'probe-kind {sum(map(len, left.values()))}, of any kind {every}')
    figures = [line.strip() for line in output.splitlines() if line.startswith('  view:')]
    with capsys.disabled():
        print(f'\n[browser] {summary.strip("= ")} in a namespace with only lo, '
              f'{seconds:.0f} s; {"; ".join(figures)}; {packets}')
    assert all(not found for found in left.values()), left
