"""
What a terminal's Ctrl-C does, done from a script: the trials of test_stop.py and make soak.

A terminal sends SIGINT to every process of its foreground group at once: the launcher
(``arm-kinematics up``) and each node it started; a launcher may forward one more, and a user
presses Ctrl-C twice. Each trial starts the launcher or a node through its console script in a
session of its own (``setsid``: its own process group, as a shell's job), sends
``kill -INT -- -PGID`` and, in most trials, a second one 0.05 to 0.5 s later. A trial passes
when every process of the group is gone within the deadline, the exit code is 0 and no
traceback was printed. Nodes stop under the load of :func:`soak_load.node_load` (fk_node: a
1 kHz joint-state stream), ``up`` under a 1 kHz joint-state stream of its own beside the mock's.

First ``up`` is left idle for IDLE_S and must say nothing twice (no numpy warning, no WARN
repeated). Run alone (``make soak`` runs it too)::

    python test/terminal_stop.py [--tries 100]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import random
import re
import signal
import sys
import time
from typing import Optional, Sequence

from arm_kinematics.bringup import nodes
from arm_kinematics.ros.child import Child, node_executable
from arm_kinematics.ros.session import RosSession
import numpy as np
from ros_harness import DEADLINE_S
import soak_load

# The second signal comes this long after the first [s] (drawn, seeded).
SECOND_SIGNAL_S = (0.05, 0.5)
# The goals: up gone this long after a group SIGINT on an idle machine [s]; each node
# as soak_load.STOP_DEADLINE_S.
UP_STOP_GOAL_S = 1.0
# How long a trial waits at most for every process of the group to be gone [s].
TRIAL_DEADLINE_S = 15.0
# How long ``up``'s nodes may take to come up on a loaded machine [s].
UP_START_TIMEOUT_S = 60.0
# How long ``up`` is left idle before its stop in the quiet trial [s].
IDLE_S = 30.0
# The joint-state stream beside ``up``'s mock [Hz].
STREAM_RATE_HZ = 1000
# How often /proc is looked at while waiting for a node's signal handlers [s].
PROC_POLL_S = 0.002
_SIGTERM_BIT = 1 << (signal.SIGTERM - 1)


@dataclasses.dataclass
class Trial:
    """One trial: what was signalled, the seconds until its group was gone, what went wrong."""

    what: str
    seconds: float = float('nan')
    problem: Optional[str] = None


def setsid_node(executable: str, *ros_args: str) -> Child:
    """Start a node's console script in a session of its own (pid = process group id)."""
    return Child.node(executable, *ros_args, prefix=('setsid',))


def group_members(pgid: int) -> list[int]:
    """Return the pids of the live processes (not zombies) of process group ``pgid``."""
    members = []
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            with open(f'/proc/{entry}/stat') as stat:
                fields = stat.read().rsplit(')', 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != 'Z':
            members.append(int(entry))
    return members


def catches_sigterm(pid: int) -> bool:
    """Return whether ``pid`` handles SIGTERM: ros.stopping is installed, rclpy still loading."""
    try:
        with open(f'/proc/{pid}/status') as status:
            for line in status:
                if line.startswith('SigCgt:'):
                    return bool(int(line.split()[1], 16) & _SIGTERM_BIT)
    except OSError:
        return False
    return False


def group_interrupt(child: Child, second_after: Optional[float]) -> float:
    """Send ``kill -INT -- -PGID``, again ``second_after`` s later if given; return when sent."""
    sent = time.monotonic()
    os.killpg(child.pid, signal.SIGINT)
    if second_after is not None:
        time.sleep(second_after)
        try:
            os.killpg(child.pid, signal.SIGINT)
        except ProcessLookupError:
            pass                 # the whole group is gone already
    return sent


def wait_group(child: Child, sent: float, deadline: float) -> tuple[bool, float]:
    """Wait for the child and its whole group; return (all gone in time, seconds since sent)."""
    ok = child.wait(deadline) and soak_load.wait_until(
        lambda: not group_members(child.pid), max(0.0, sent + deadline - time.monotonic()),
        PROC_POLL_S)
    return ok, time.monotonic() - sent


def interrupt(trial: Trial, child: Child, second_after: Optional[float],
              deadline: float) -> Trial:
    """Send the group SIGINT(s), wait for the group, and judge how the child ended."""
    sent = group_interrupt(child, second_after)
    ok, trial.seconds = wait_group(child, sent, deadline)
    output = child.stdout() + child.stderr()
    if not ok:
        left = group_members(child.pid)
        trial.problem = (f'{trial.what}: still running {deadline:g} s after the group SIGINT '
                         f'(pids {left or [child.pid]})')
    elif child.returncode != 0 or 'Traceback' in output:
        trial.problem = f'{trial.what}: exited {child.returncode}: {output[-1500:]}'
    return trial


def node_trial(ros: RosSession, executable: str, second_after: Optional[float],
               deadline: float = soak_load.STOP_DEADLINE_S) -> Trial:
    """Give a node up and running under its load a group SIGINT (and maybe a second)."""
    trial = Trial(f'{executable} (second SIGINT {_after(second_after)})')
    node, load, trial.problem = soak_load.start_under_load(ros, executable, ('setsid',))
    try:
        return trial if trial.problem else interrupt(trial, node, second_after, deadline)
    finally:
        node.close()
        load.close()


def early_trial(executable: str, second_after: Optional[float],
                deadline: float = soak_load.STOP_DEADLINE_S) -> Trial:
    """Give a node a group SIGINT (and maybe a second) as soon as its console script runs."""
    trial = Trial(f'{executable} while loading (second SIGINT {_after(second_after)})')
    node = setsid_node(executable)
    try:
        if not soak_load.wait_until(lambda: catches_sigterm(node.pid) or not node.alive(),
                                    DEADLINE_S, PROC_POLL_S):
            trial.problem = f'{executable}: no SIGTERM handler within {DEADLINE_S:g} s'
            return trial
        return interrupt(trial, node, second_after, deadline)
    finally:
        node.close()


def up_trial(ros: RosSession, second_after: Optional[float], stream: bool,
             deadline: float = TRIAL_DEADLINE_S) -> Trial:
    """Give ``arm-kinematics up``, its nodes up, a group SIGINT (and maybe a second)."""
    trial = Trial(f'arm-kinematics up{" under a joint-state stream" if stream else ""} '
                  f'(second SIGINT {_after(second_after)})')
    names = {spec.name for spec in nodes()}
    before = soak_load.node_endpoints(ros, names)     # the last trial's, if still listed
    up = Child(['setsid', node_executable('arm-kinematics'), 'up'], label='up')
    # The stream starts beside up (its imports while up's nodes load); it waits for fk_node.
    load = [soak_load.script(
        'publish', '--rate', str(STREAM_RATE_HZ), '--seconds', '3600', '--reliability',
        'best_effort', '--depth', '100', '--no-barrier', '--wait', str(UP_START_TIMEOUT_S))
    ] if stream else []
    try:
        if not ros.spin_until(lambda: soak_load.new_nodes_up(ros, names, before) or not (
                up.alive()), UP_START_TIMEOUT_S) or not up.alive():
            trial.problem = f'up did not bring its nodes up: {up.stderr()[-1500:]}'
            return trial
        if stream:
            if not soak_load.wait_until(lambda: 'publishing' in load[0].stdout() or not (
                    load[0].alive()), UP_START_TIMEOUT_S, PROC_POLL_S) or not load[0].alive():
                trial.problem = f'the joint-state stream did not start: {load[0].stderr()[-500:]}'
                return trial
            ros.spin_for(soak_load.LOAD_BEFORE_STOP_S)
        return interrupt(trial, up, second_after, deadline)
    finally:
        for pid in group_members(up.pid):      # a trial that failed may leave nodes behind
            os.kill(pid, signal.SIGKILL)
        up.close()
        for child in load:
            child.close()


def idle_trial(ros: RosSession, seconds: float = IDLE_S) -> Trial:
    """
    Leave ``arm-kinematics up`` idle for ``seconds`` (the arm never commanded), then stop it.

    A problem if anything printed a Python warning (numpy's RuntimeWarning, ...) or the same
    WARN twice (numbers aside): an idle bring-up says each thing once.
    """
    trial = Trial(f'arm-kinematics up idle for {seconds:g} s')
    names = {spec.name for spec in nodes()}
    up = Child(['setsid', node_executable('arm-kinematics'), 'up'], label='up')
    try:
        if not ros.spin_until(lambda: names <= set(ros.node.get_node_names()) or not up.alive(),
                              UP_START_TIMEOUT_S) or not up.alive():
            trial.problem = f'up did not bring its nodes up: {up.stderr()[-1500:]}'
            return trial
        time.sleep(seconds)
        interrupt(trial, up, None, TRIAL_DEADLINE_S)
        output = up.stdout() + up.stderr()
        warns = [re.sub(r'[-+]?\d[\d.e+-]*', '#', line.split(']', 2)[-1])
                 for line in output.splitlines() if line.startswith('[WARN]')]
        repeated = sorted({w for w in warns if warns.count(w) > 1})
        python_warnings = [line for line in output.splitlines() if 'Warning:' in line]
        if trial.problem is None and (repeated or python_warnings):
            trial.problem = (f'{trial.what}: repeated WARN {repeated}, Python warnings '
                             f'{python_warnings[:5]}')
        return trial
    finally:
        for pid in group_members(up.pid):
            os.kill(pid, signal.SIGKILL)
        up.close()


def _after(second_after: Optional[float]) -> str:
    return 'none' if second_after is None else f'{second_after:.2f} s later'


def second_signals(tries: int, seed: int) -> list[Optional[float]]:
    """Return ``tries`` delays of the second signal: a quarter None (no second), the rest drawn."""
    draw = random.Random(seed)
    return [None if i % 4 == 0 else round(draw.uniform(*SECOND_SIGNAL_S), 3)
            for i in range(tries)]


def summary(trials: Sequence[Trial], goal_s: float) -> str:
    """One line: clean count, within the goal, seconds p50 / max."""
    seconds = [t.seconds for t in trials if not t.problem]
    clean = len(seconds)
    within = sum(s <= goal_s for s in seconds)
    p50, worst = (np.percentile(seconds, 50), max(seconds)) if seconds else (np.nan, np.nan)
    return (f'{clean} of {len(trials)} clean (exit 0, no traceback, group gone), {within} '
            f'within {goal_s:g} s; stop p50 {p50:.2f} s, max {worst:.2f} s')


def terminal_trials(tries: int, seed: int = 0) -> list[str]:
    """Run ``tries`` of each trial, print the figures; return the problems."""
    problems = []
    delays = second_signals(tries, seed)
    with RosSession('terminal_trials') as ros:
        idle = idle_trial(ros)
        print(f'[terminal] {idle.what}: ' + (idle.problem or 'no Python warning, no WARN twice; '
                                             f'then stopped in {idle.seconds:.2f} s'), flush=True)
        problems += [idle.problem] if idle.problem else []
        for stream in (False, True):
            trials = [up_trial(ros, d, stream) for d in delays]
            print(f'[terminal] arm-kinematics up{" + 1 kHz joint_states" if stream else ""}: '
                  f'{summary(trials, UP_STOP_GOAL_S)}', flush=True)
            problems += [t.problem for t in trials if t.problem]
        for executable in soak_load.STOP_NODES:
            for kind, run, goal in (
                    ('running, under load', lambda d: node_trial(ros, executable, d),
                     soak_load.STOP_DEADLINE_S),
                    ('while loading', lambda d: early_trial(executable, d),
                     soak_load.STOP_DEADLINE_S)):
                trials = [run(d if d is not None else 0.1) for d in delays]
                print(f'[terminal] {executable} {kind}, two group SIGINTs: '
                      f'{summary(trials, goal)}', flush=True)
                problems += [t.problem for t in trials if t.problem]
    return problems


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the trials; exit 1 if any failed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tries', type=int, default=100)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_DOMAIN_ID', str(10 + os.getpid() % 90))
    problems = terminal_trials(args.tries, args.seed)
    for problem in problems:
        print(f'terminal: FAILED: {problem}', file=sys.stderr)
    return 1 if problems else 0


if __name__ == '__main__':
    sys.exit(main())
