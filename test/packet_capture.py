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
# and shared memory (TCP needs an XML profile the project never sets). Any program sends such
# packets (a DNS lookup is UDP): this filter only gives the figures, OURS_FILTER is asserted.
DDS_FILTER = 'udp or igmp or ip multicast or ip6 multicast'
# RTPS ports (the DDS-RTPS spec's well-known ports, as Fast DDS uses them): domain d owns
# 7400 + 250 d upwards, its multicast and unicast discovery and user ports for every
# participant (+0, +1, +10 + 2 p, +11 + 2 p) within the 250 of its block.
RTPS_PORT_BASE, RTPS_DOMAIN_GAIN = 7400, 250
# Chromium's IPv6 reachability probe connects a UDP socket to this address (port 80).
CHROMIUM_PROBE = '2001:4860:4860::8888'


def ours_filter(domain_id: int) -> str:
    """
    Return the filter of what a test on ``domain_id`` could have sent (asserted on).

    UDP from or to the domain's RTPS ports (DDS of this run, any transport kind), and anything
    to Chromium's probe address but DNS. Not the host's other traffic: another program's DNS
    lookups, its multicast or its DDS on another domain. Left out as well, since any program
    causes them: IGMP joins and IPv6 neighbour solicitations (which name no port or program).
    """
    low = RTPS_PORT_BASE + RTPS_DOMAIN_GAIN * domain_id
    return (f'(udp portrange {low}-{low + RTPS_DOMAIN_GAIN - 1}) or '
            f'(ip6 dst host {CHROMIUM_PROBE} and not port 53)')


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
