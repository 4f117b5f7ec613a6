"""
Confinement: with the project's environment DDS stays on this machine; across hosts it works.

Captures (test/packet_capture.py) run tcpdump on every host interface that is up, except
loopback (an interface that is down carries nothing), outbound only (``-Q out``), and count
three things: every packet and those of a kind DDS sends (UDP, IGMP, multicast: any program's,
a DNS lookup too), for the figures, and those this test could have caused, which must be zero:
UDP on the RTPS ports of the test's ROS domain (packet_capture.ours_filter). TCP is not among
them: Fast DDS's transports here are UDPv4 and shared memory (TCP needs an XML profile the
project never sets).

* One host: fk_node and ik_node as processes, this process as probe (a joint_states
  publisher, an ee_pose subscriber, a compute_fk call) and the CLI through the venv's
  ``arm-kinematics`` shim (which sources tools/env.sh) for call-ik and echo-pose.
* Two hosts: network namespaces made here, joined by a veth pair with addresses of their own
  (ARM_ADDRESS, NODES_ADDRESS); the "arm" host runs the joint_states publisher (standing in
  for the mock arm), ``echo-pose`` and ``call-ik``, the "nodes" host fk_node and ik_node.
  tools/env.sh keeps DDS on localhost, so these children get their environment from here:
  discovery on the link (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET: the veth is each namespace's
  only non-loopback interface) or unicast to the peer (LOCALHOST plus ROS_STATIC_PEERS), and
  FASTDDS_BUILTIN_TRANSPORTS=UDPv4, since the namespaces share /dev/shm as real hosts do not.
  A capture on the veth must see RTPS (the traffic did cross there, and the filter sees it),
  the host's interfaces nothing. The namespaces are deleted at the end, pass or fail.

Skipped, with the reason, where tcpdump is missing (CI installs it) or this is not root (a
capture on the host's interfaces needs CAP_NET_RAW there, which no user namespace gives), and
for the two hosts where ``ip netns`` fails.
"""

import json
import os
import shutil
import signal
import subprocess

from arm_kinematics.core.config import default_config
from arm_kinematics.core.kinematics import fk_position
from arm_kinematics.ros.child import Child, STOP_TIMEOUT_S
from arm_kinematics.ros.common import JOINT_STATE_QOS
from arm_kinematics.ros.session import RosSession
from arm_kinematics_interfaces.srv import ComputeFK
from geometry_msgs.msg import PoseStamped
import numpy as np
from packet_capture import Capture, DDS_FILTER, host_interfaces, ours_filter
import pytest
from ros_harness import DEADLINE_S, INSTALL_LIB, REPO
from sensor_msgs.msg import JointState
import soak_load

# Real nodes over DDS, and long-running (make test-fast skips them).
pytestmark = [pytest.mark.ros, pytest.mark.slow]

ARM = default_config()
NAMES = list(ARM.joint_names)
# RTPS: every RTPS message starts with these four bytes ('RTPS') after the UDP header.
RTPS_FILTER = 'udp and udp[8:4] = 0x52545053'
TARGET = (0.25, 0.05, 0.05)
ARM_ADDRESS, NODES_ADDRESS = '10.201.0.1', '10.201.0.2'
PREFIX_LENGTH = 24
SHIM = REPO / '.venv' / 'bin' / 'arm-kinematics'
CLI = str(INSTALL_LIB / 'arm-kinematics')
# A cross-host run: discovery, then a few poses and one answer [s].
CROSS_TIMEOUT_S = 20.0


def show(capsys, text: str) -> None:
    with capsys.disabled():
        print('\n' + text)


@pytest.fixture
def tcpdump():
    if shutil.which('tcpdump') is None:
        pytest.skip('tcpdump is not installed (CI installs it: apt-get install tcpdump)')
    if os.geteuid() != 0:
        pytest.skip("capturing on the host's interfaces needs root (CAP_NET_RAW there; a "
                    'user namespace gives it only inside); this is not root')


def stop_all(children) -> None:
    """SIGINT every child that runs, at once; wait for each, SIGKILL after STOP_TIMEOUT_S."""
    for child in children:
        if child.alive():
            child.process.send_signal(signal.SIGINT)
    for child in children:
        if not child.wait(STOP_TIMEOUT_S):
            child.kill()


def cli_command():
    """Return the CLI as a user runs it after `. .venv/bin/activate` (a shim sourcing env.sh)."""
    return [str(SHIM)] if SHIM.is_file() else [CLI]


# --- one host ------------------------------------------------------------------------------------

def test_nothing_leaves_the_machine_with_the_projects_environment(tcpdump, children, tmp_path,
                                                                  capsys):
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in os.environ
    up, down = host_interfaces()
    capture = Capture(up, tmp_path)
    ros = RosSession('test_probe')
    try:
        fk = Child.node('fk_node')
        ik = Child.node('ik_node')
        children.extend((fk, ik))
        # Publisher and subscriber (this process) with fk_node, and a service call.
        poses = ros.collect(PoseStamped, 'ee_pose')
        publisher = ros.node.create_publisher(JointState, 'joint_states', JOINT_STATE_QOS)
        state = JointState(name=NAMES, position=soak_load.FIXED_Q)
        assert ros.publish_until(publisher, state, lambda: len(poses) >= 3)
        client = ros.node.create_client(ComputeFK, 'compute_fk')
        assert ros.call(client, ComputeFK.Request(joint_names=NAMES, positions=[0.0] * 5)).success
        # The CLI, processes of its own (both at once), with fk_node and ik_node.
        echo = Child([*cli_command(), 'echo-pose', '--count', '2', '--json', '--timeout',
                      str(DEADLINE_S)])
        call = Child([*cli_command(), 'call-ik', *map(str, TARGET), '--json', '--timeout',
                      str(DEADLINE_S)])
        children.extend((echo, call))
        assert ros.publish_until(publisher, state, lambda: not echo.alive(), timeout=2 * (
            DEADLINE_S))
        assert call.wait(3 * DEADLINE_S), 'call-ik did not finish'
    finally:
        ros.close()
        stop_all(children)
        capture.stop()
    assert echo.process.returncode == 0, echo.stderr()
    pose = json.loads(echo.stdout().splitlines()[0])
    np.testing.assert_allclose([pose['position'][k] for k in 'xyz'],
                               fk_position(soak_load.FIXED_Q, ARM), atol=1e-12)
    assert call.process.returncode == 0, call.stderr()
    answer = json.loads(call.stdout())
    np.testing.assert_allclose(fk_position(answer['positions'], ARM), TARGET, atol=1e-9)
    left = {i: capture.packets(i, ours_filter(int(os.environ['ROS_DOMAIN_ID']))) for i in up}
    kind = sum(len(capture.packets(i, DDS_FILTER)) for i in up)
    every = {i: len(capture.packets(i)) for i in up}
    show(capsys, f'[confinement] one host, outbound on {", ".join(up) or "no interface"} '
         f'(down, so carrying nothing: {", ".join(down) or "none"}): DDS packets of domain '
         f'{os.environ["ROS_DOMAIN_ID"]} {sum(map(len, left.values()))}; the host\'s of DDS '
         f'kind {kind}, of any kind {sum(every.values())}')
    assert all(not packets for packets in left.values()), left


# --- two hosts ----------------------------------------------------------------------------------

def ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(['ip', *args], capture_output=True, text=True, timeout=DEADLINE_S)
    if check and done.returncode:
        raise RuntimeError(f'ip {" ".join(args)}: {done.stderr.strip()}')
    return done


def delete_namespace(name: str) -> None:
    """Kill what still runs in a namespace of ours (by pid), then delete it."""
    pids = ip('netns', 'pids', name, check=False).stdout.split()
    for pid in pids:
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (OSError, ValueError):
            pass
    ip('netns', 'delete', name, check=False)


@pytest.fixture
def two_hosts():
    """Namespaces 'arm' and 'nodes' of this test process, joined by a veth pair."""
    if os.geteuid() != 0:
        pytest.skip('network namespaces need root; this is not root')
    if shutil.which('ip') is None:
        pytest.skip('ip (iproute2) is not installed (CI installs it: apt-get install iproute2)')
    tag = f'akt{os.getpid()}'
    arm, nodes = f'{tag}a', f'{tag}n'
    # Namespaces left by a run of ours that was killed (its pid is gone) go first.
    for line in ip('netns', 'list', check=False).stdout.splitlines():
        name = line.split()[0] if line.split() else ''
        if name.startswith('akt') and name[3:-1].isdigit() and not os.path.exists(
                f'/proc/{name[3:-1]}'):
            delete_namespace(name)
    try:
        made = ip('netns', 'add', arm, check=False)
        if made.returncode:
            pytest.skip(f'ip netns add failed: {made.stderr.strip()}')
        ip('netns', 'add', nodes)
        ip('link', 'add', f'{arm}v', 'type', 'veth', 'peer', 'name', f'{nodes}v')
        for name, address in ((arm, ARM_ADDRESS), (nodes, NODES_ADDRESS)):
            ip('link', 'set', f'{name}v', 'netns', name)
            ip('-n', name, 'addr', 'add', f'{address}/{PREFIX_LENGTH}', 'dev', f'{name}v')
            ip('-n', name, 'link', 'set', 'lo', 'up')
            ip('-n', name, 'link', 'set', f'{name}v', 'up')
        yield {'arm': arm, 'nodes': nodes}
    finally:
        for name in (arm, nodes):
            delete_namespace(name)
        ip('link', 'delete', f'{arm}v', check=False)   # only if the move failed half-way


def netns_env(discovery: str, peer: str) -> dict:
    """Environment of a child in a namespace: the test's, with DDS allowed over the veth."""
    env = os.environ.copy()
    env['FASTDDS_BUILTIN_TRANSPORTS'] = 'UDPv4'
    env.pop('ROS_STATIC_PEERS', None)
    if discovery == 'SUBNET':
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    else:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env['ROS_STATIC_PEERS'] = peer
    return env


@pytest.mark.parametrize('discovery', ['SUBNET', 'STATIC_PEERS'])
def test_two_hosts_in_namespaces_pose_and_ik_answer_cross_the_veth_only(
        tcpdump, two_hosts, children, tmp_path, capsys, discovery):
    arm, nodes = two_hosts['arm'], two_hosts['nodes']
    in_arm, in_nodes = ('ip', 'netns', 'exec', arm), ('ip', 'netns', 'exec', nodes)
    arm_env, nodes_env = netns_env(discovery, NODES_ADDRESS), netns_env(discovery, ARM_ADDRESS)
    up, _ = host_interfaces()
    (tmp_path / 'host').mkdir()
    (tmp_path / 'veth').mkdir()
    host = Capture(up, tmp_path / 'host')
    veth = None
    try:
        veth = Capture([f'{arm}v'], tmp_path / 'veth', prefix=in_arm, direction='inout')
        children.append(Child.node('fk_node', env=nodes_env, prefix=in_nodes))
        children.append(Child.node('ik_node', env=nodes_env, prefix=in_nodes))
        children.append(soak_load.script(
            'publish', '--rate', '50', '--seconds', str(CROSS_TIMEOUT_S + DEADLINE_S),
            '--reliability', 'reliable', '--depth', '10', '--fixed', '--no-barrier',
            env=arm_env, prefix=in_arm))
        echo = Child([*in_arm, CLI, 'echo-pose', '--count', '3', '--json', '--timeout',
                      str(CROSS_TIMEOUT_S)], env=arm_env)
        call = Child([*in_arm, CLI, 'call-ik', *map(str, TARGET), '--json', '--timeout',
                      str(CROSS_TIMEOUT_S)], env=arm_env)
        children.extend((echo, call))
        for child in (echo, call):
            child.wait(CROSS_TIMEOUT_S + DEADLINE_S)
    finally:
        stop_all(children)
        if veth is not None:
            veth.stop()
        host.stop()
    assert echo.process.returncode == 0, echo.stderr()
    poses = [json.loads(line) for line in echo.stdout().splitlines()]
    assert len(poses) == 3
    np.testing.assert_allclose([poses[0]['position'][k] for k in 'xyz'],
                               fk_position(soak_load.FIXED_Q, ARM), atol=1e-12)
    assert call.process.returncode == 0, call.stderr()
    answer = json.loads(call.stdout())
    assert answer['success'] and answer['status'] == 'SUCCESS'
    np.testing.assert_allclose(fk_position(answer['positions'], ARM), TARGET, atol=1e-9)
    rtps = veth.packets(f'{arm}v', RTPS_FILTER)
    sources = sorted({line.split()[2].rsplit('.', 1)[0] for line in rtps})
    left = {i: host.packets(i, ours_filter(int(os.environ['ROS_DOMAIN_ID']))) for i in up}
    position = ', '.join(f'{poses[0]["position"][k]:.6f}' for k in 'xyz')
    show(capsys, f'[confinement] two hosts ({discovery}): pose ({position}) m and IK '
         f'answer {answer["status"]} crossed; RTPS packets on the veth {len(rtps)} from '
         f'{", ".join(sources)}; DDS packets of the domain out of the host on '
         f'{", ".join(up)}: '
         f'{sum(map(len, left.values()))}')
    assert ARM_ADDRESS in sources and NODES_ADDRESS in sources
    assert all(not packets for packets in left.values()), left
