"""
What serving the browser view costs the arm: mock_hardware's and fk_node's CPU, view off and on.

Figures, not asserts. The mock publishes joint states at PUBLISH_RATE_HZ, fk_node turns each
into a pose; in alternating blocks of BLOCK_S wall seconds ``arm-kinematics view`` runs or not
(its ROS node subscribes to joint_states and ee_pose best effort depth 1, and draws at 30 fps).
Reported: the two nodes' CPU seconds per wall second (median of the blocks) in each state, their
ratio, and the view's own CPU. The page's drawing in a browser costs the browser and the view
server, not these nodes (the server sends the same frames to any number of pages), so no
browser is started here.

``python bench/view_bench.py`` runs it alone; bench/run.py runs it when its MODULES lists
``view_bench``.
"""

from __future__ import annotations

import os
import re
import statistics
import time

from arm_kinematics.ros.child import Child, node_executable

PUBLISH_RATE_HZ = 1000.0
BLOCK_S = 5.0
BLOCKS = 3                    # of each state, alternating
WARM_UP_S = 3.0
GOAL_RATIO = 1.05             # "nothing measurable": within the blocks' own spread
VIEW_START_S = 20.0


def cpu_rate(children: list[Child], seconds: float) -> float:
    """CPU seconds per wall second of ``children`` together over ``seconds``."""
    before = sum(c.cpu_seconds() for c in children)
    start = time.monotonic()
    time.sleep(seconds)
    return (sum(c.cpu_seconds() for c in children) - before) / (time.monotonic() - start)


def start_view() -> Child:
    """Start ``arm-kinematics view`` on a free port; return once it serves."""
    view = Child([str(node_executable('arm-kinematics')), 'view', '--port', '0'])
    deadline = time.monotonic() + VIEW_START_S
    while time.monotonic() < deadline:
        if re.search(r'serving http://', view.stdout()):
            return view
        view.check_alive()
        time.sleep(0.1)
    view.stop()
    raise RuntimeError(f'arm-kinematics view did not serve within {VIEW_START_S:g} s')


def rows() -> tuple[list[float], list[float], list[float]]:
    """CPU rates of the two nodes without the view, with it, and the view's own, per block."""
    nodes = [Child.node('mock_hardware', '-p', f'publish_rate:={PUBLISH_RATE_HZ}'),
             Child.node('fk_node')]
    off, on, view_cpu = [], [], []
    try:
        time.sleep(WARM_UP_S)
        for _ in range(BLOCKS):
            off.append(cpu_rate(nodes, BLOCK_S))
            view = start_view()
            try:
                time.sleep(WARM_UP_S)
                before = view.cpu_seconds()
                start = time.monotonic()
                on.append(cpu_rate(nodes, BLOCK_S))
                view_cpu.append((view.cpu_seconds() - before) / (time.monotonic() - start))
            finally:
                view.stop()
        for node in nodes:
            node.check_alive()
    finally:
        for node in nodes:
            node.stop()
    return off, on, view_cpu


def main() -> None:
    """Run the view's cost benchmark and print its table."""
    print("== The browser view's cost to the arm (bench/view_bench.py) ==")
    print(f'{os.cpu_count()} CPUs, load average '
          + ' '.join(f'{load:.2f}' for load in os.getloadavg()))
    off, on, view_cpu = rows()
    ratio = statistics.median(on) / statistics.median(off)
    spread = (max(off) - min(off)) / statistics.median(off)
    print(f'mock_hardware ({PUBLISH_RATE_HZ:g} Hz) + fk_node CPU [s/s], view off: '
          + ' '.join(f'{v:.3f}' for v in off))
    print('                                              view on:  '
          + ' '.join(f'{v:.3f}' for v in on))
    print(f'ratio on/off (medians) {ratio:.3f}; spread of the off blocks {spread:.1%}; goal <= '
          f'{GOAL_RATIO:g} {"met" if ratio <= GOAL_RATIO else "NOT met"}; the view itself '
          f'{statistics.median(view_cpu):.3f} s/s')


if __name__ == '__main__':
    import sys

    sys.exit(main())
