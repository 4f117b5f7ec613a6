"""
Packet captures of what leaves this machine (test/test_confinement.py, test/test_browser.py).

tcpdump on every host interface that is up, except loopback (an interface that is down
carries nothing), outbound only (``-Q out``), into pcap files read back with a filter.
"""

import pathlib
import signal
import subprocess

from arm_kinematics.ros.child import Child
from ros_harness import DEADLINE_S
import soak_load

# What DDS can put on a wire: UDP (RTPS and its discovery), IGMP (multicast group joins) and
# any IPv4/IPv6 multicast (Chromium's IPv6 probe, outside a namespace, sent a neighbour
# solicitation: IPv6 multicast). TCP is not among them: Fast DDS's transports here are UDPv4
# and shared memory (TCP needs an XML profile the project never sets).
DDS_FILTER = 'udp or igmp or ip multicast or ip6 multicast'


def host_interfaces() -> tuple[list[str], list[str]]:
    """Non-loopback interfaces of this namespace: (up, down), from /sys/class/net."""
    up, down = [], []
    for path in sorted(pathlib.Path('/sys/class/net').iterdir()):
        if path.name == 'lo':
            continue
        flags = int((path / 'flags').read_text(), 16)
        (up if flags & 0x1 else down).append(path.name)
    return up, down


class Capture:
    """``tcpdump -Q out`` on some interfaces (optionally inside a netns), into pcap files."""

    def __init__(self, interfaces, directory: pathlib.Path, prefix=(), direction='out'):
        self.files = {}
        self.dumps = []
        for interface in interfaces:
            pcap = directory / f'{interface}.pcap'
            self.files[interface] = pcap
            self.dumps.append(Child([*prefix, 'tcpdump', '-i', interface, '-n', '-U', '-Q',
                                     direction, '-w', str(pcap)]))
        for dump, interface in zip(self.dumps, self.files):
            if not soak_load.wait_until(lambda: 'listening on' in dump.stderr() or (
                    not dump.alive()), DEADLINE_S, 0.02) or not dump.alive():
                self.stop()
                raise RuntimeError(f'tcpdump on {interface} did not start: {dump.stderr()}')

    def stop(self) -> None:
        for dump in self.dumps:
            dump.stop(signal.SIGINT)

    def packets(self, interface: str, expression: str = '') -> list[str]:
        """Return the captured packets of ``interface`` matching ``expression``, one a line."""
        done = subprocess.run(['tcpdump', '-r', str(self.files[interface]), '-n', '-tt',
                               *([expression] if expression else [])],
                              capture_output=True, text=True, timeout=DEADLINE_S)
        return done.stdout.splitlines()
