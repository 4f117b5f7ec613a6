"""
Kinematics benchmark: our closed-form FK and IK against ikpy, Pinocchio and roboticstoolbox.

Figures, not asserts. What is measured, all in one process on the default arm
(``config/arm.yaml``):

* FK, one call: :func:`fk_base_to_tool` on one fixed joint vector, timed with
  ``timeit.repeat(number=FK_NUMBER, repeat=FK_REPEAT)``; the median run / FK_NUMBER is the time
  per call. :func:`fk_seed_product` (numpy product of doc/derivation.md's twelve matrices) is a
  reference row. Each peer computes the tool0 pose of the generated URDF (written to a temp
  file): ikpy ``Chain.forward_kinematics``, Pinocchio ``forwardKinematics`` +
  ``updateFramePlacement`` (``data.oMf``), roboticstoolbox ``ETS.eval``. The max error of an FK
  row is its largest pose-matrix element difference from ours over FK_CHECKS random joint
  vectors and the zero vector (ours: from :func:`fk_seed_product`).
* IK, one call: IK_TARGETS tool-down targets (FK of seeded random joints with
  q1 + q2 + q3 = pi/2), each call timed on its own with ``perf_counter``; the median call is
  reported (ours over IK_REPEAT passes). Ours solves position + tool-down + roll 0 with
  ``ik(all_branches=False)`` (best) and ``ik()`` (all branches); the peers solve the easier
  position-only problem: ikpy ``inverse_kinematics``, Pinocchio damped least squares (the
  classic example loop on the tool0 frame), roboticstoolbox ``ik_LM`` with a position mask, at
  its default tol and at tol=1e-10. Success is judged by OUR FK, not the solver's flag: the
  answer's tool position error ``|fk_base_to_tool(q) - target|`` must be <= SUCCESS_TOLERANCE;
  the max error is reported too (for all branches: every returned solution must pass).
* Batched throughput: :func:`fk_base_to_tool_batch` on BATCH_SIZE random joint vectors and
  :func:`ik_batch` on BATCH_SIZE tool-down targets (every valid branch checked as above); the
  median of BATCH_RUNS runs. The peers have no batch API except roboticstoolbox's
  ``ETS.eval`` on (N, 5): they loop over PEER_FK_BATCH joint vectors, and their batched IK
  figure is the total of the single-call pass (IK_TARGETS calls).

Ratio: the row's time per item over ours in the same operation (> 1: slower than ours).
roboticstoolbox's ik_LM starts (and restarts) from random joints of its own generator, which
the library seeds itself: its figures repeat from run to run but depend on the call order. A
peer that is not installed is skipped with a note.
"""

from __future__ import annotations

import gc
import importlib.metadata
import math
import os
import pathlib
import platform
import statistics
import tempfile
import time
import timeit
from typing import Callable, NamedTuple, Optional

from arm_kinematics.core.config import ArmConfig, default_config
from arm_kinematics.core.kinematics import (CHUNK_ROWS, fk_base_to_tool, fk_base_to_tool_batch,
                                            ik, ik_batch, TOOL_DOWN_PITCH)
from arm_kinematics.core.names import BASE_FRAME, TOOL_FRAME
from arm_kinematics.core.urdf import arm_urdf
import numpy as np
from reference import fk_seed_product

SEED = 20240611
FK_NUMBER = 2000             # single FK calls per timeit run
FK_REPEAT = 11               # timeit runs per single FK row (median)
FK_CHECKS = 1000             # random joint vectors on which every FK is compared with ours
IK_TARGETS = 1000            # tool-down targets for the single IK rows, ours and peers
IK_REPEAT = 10               # passes of our single IK over the targets (peers: one pass)
BATCH_SIZE = 1_000_000       # inputs of our batched FK and IK
BATCH_RUNS = 5               # runs per batched row (median)
PEER_FK_BATCH = 20_000       # joint vectors of a peer's batched FK (a loop for most)
PEER_BATCH_RUNS = 3          # runs per peer batched FK row (median)
CHECK_CHUNK = 100_000        # targets per chunk when checking ik_batch's answers with our FK
SUCCESS_TOLERANCE = 1e-6     # an IK answer succeeds when our FK puts the tool this close [m]
PIN_TOLERANCE = 1e-12        # Pinocchio DLS: stop at this position error [m]
PIN_MAX_ITERATIONS = 1000
PIN_STEP = 0.1               # integration step of the example loop
PIN_DAMPING = 1e-12
RTB_TIGHT_TOLERANCE = 1e-10  # ik_LM again with this tol (residual 0.5 |e|^2, not metres)
POSITION_MASK = np.array((1.0, 1.0, 1.0, 0.0, 0.0, 0.0))  # roboticstoolbox: position only

FK_SINGLE = 'FK, one call'
IK_BEST = 'IK, one call, best branch'
IK_ALL = 'IK, one call, all branches'
FK_BATCH = 'FK, batched'
IK_BATCH = 'IK, batched'
# Our goals (informational): operation -> (seconds per item at most, text).
TIME_GOALS = {
    FK_SINGLE: (4e-6, '<= 4 us'),
    IK_BEST: (5e-6, '<= 5 us'),
    IK_ALL: (10e-6, '<= 10 us'),
    FK_BATCH: (1 / 5e6, '>= 5e6/s'),
    IK_BATCH: (1 / 2e6, '>= 2e6/s'),
}
ACCURACY_GOAL = 1e-12        # our IK: 100 % success with errors at most this [m]


class Row(NamedTuple):
    """One table row: seconds per item, IK success share (None: n/a) and max error."""

    operation: str
    implementation: str
    seconds: float
    success: Optional[float]
    max_error: float
    ours: bool = False


class Peer(NamedTuple):
    """A peer library: FK of one q (5,) and of q (N, 5), IK solvers (position, pose) -> q."""

    name: str
    fk: Callable[[np.ndarray], np.ndarray]
    fk_batch: Callable[[np.ndarray], np.ndarray]
    fk_batch_name: str
    solvers: tuple[tuple[str, Callable[[np.ndarray, np.ndarray], np.ndarray]], ...]


# ---------------------------------------------------------------------------------------------
# Peers, each built from the URDF file; importing them is deferred so a missing one is skipped
# ---------------------------------------------------------------------------------------------

def _looped(fk: Callable[[np.ndarray], np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    return lambda qs: np.array([fk(q) for q in qs])


def ikpy_peer(urdf_path: str, arm: ArmConfig) -> Peer:
    """Ikpy: links base_link (fixed origin), the five joints, tool0_joint (fixed)."""
    from ikpy.chain import Chain

    mask = [False] + [True] * len(arm.joint_names) + [False]
    chain = Chain.from_urdf_file(urdf_path, base_elements=[BASE_FRAME], active_links_mask=mask)
    names = tuple(link.name for link, active in zip(chain.links, mask) if active)
    assert names == arm.joint_names, names
    full = np.zeros(len(chain.links))

    def fk(q: np.ndarray) -> np.ndarray:
        full[mask] = q
        return chain.forward_kinematics(full)

    def solve(position: np.ndarray, pose: np.ndarray) -> np.ndarray:
        return chain.inverse_kinematics(position)[mask]

    return Peer('ikpy', fk, _looped(fk), 'ikpy loop', (('ikpy inverse_kinematics', solve),))


def pinocchio_peer(urdf_path: str, arm: ArmConfig) -> Peer:
    """Pinocchio: the tool0 frame; IK by damped least squares on position only."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(urdf_path)
    data = model.createData()
    frame = model.getFrameId(TOOL_FRAME)
    assert tuple(model.names[1:]) == arm.joint_names, model.names
    eye3 = np.eye(3)

    def fk(q: np.ndarray) -> np.ndarray:
        pin.forwardKinematics(model, data, q)
        return pin.updateFramePlacement(model, data, frame).homogeneous

    def solve(position: np.ndarray, pose: np.ndarray) -> np.ndarray:
        # The classic example (inverse-kinematics-3d.py) on a frame: error and Jacobian local.
        desired = pin.SE3(eye3, position)
        q = pin.neutral(model)
        for _ in range(PIN_MAX_ITERATIONS):
            pin.forwardKinematics(model, data, q)
            error = pin.updateFramePlacement(model, data, frame).actInv(desired).translation
            if np.linalg.norm(error) < PIN_TOLERANCE:
                break
            jac = -pin.computeFrameJacobian(model, data, q, frame)[:3]
            step = -jac.T.dot(np.linalg.solve(jac.dot(jac.T) + PIN_DAMPING * eye3, error))
            q = pin.integrate(model, q, step * PIN_STEP)
        return q

    return Peer('pinocchio', fk, _looped(fk), 'pinocchio loop', (('pinocchio DLS', solve),))


def rtb_peer(urdf_path: str, arm: ArmConfig) -> Peer:
    """Roboticstoolbox-python: the base_link -> tool0 ETS; IK by ik_LM with a position mask."""
    import roboticstoolbox as rtb
    from roboticstoolbox.models.URDF.URDFRobot import URDF_read

    links, name, _ = URDF_read(urdf_path)
    robot = rtb.Robot(links, name=name)
    ets = robot.ets(start=BASE_FRAME, end=TOOL_FRAME)
    assert ets.n == len(arm.joint_names), ets

    def solve(position: np.ndarray, pose: np.ndarray) -> np.ndarray:
        return robot.ik_LM(pose, end=TOOL_FRAME, mask=POSITION_MASK).q

    def solve_tight(position: np.ndarray, pose: np.ndarray) -> np.ndarray:
        return robot.ik_LM(pose, end=TOOL_FRAME, mask=POSITION_MASK, tol=RTB_TIGHT_TOLERANCE).q

    return Peer('rtb ETS.eval', ets.eval, ets.eval, 'rtb ETS.eval (N, 5)',
                (('rtb ik_LM', solve), (f'rtb ik_LM tol={RTB_TIGHT_TOLERANCE:g}', solve_tight)))


PEERS = (('ikpy', ikpy_peer), ('pin', pinocchio_peer), ('roboticstoolbox-python', rtb_peer))


def load_peers(urdf_path: str, arm: ArmConfig) -> list[Peer]:
    """Every installed peer, printing a note for each one that is not."""
    peers = []
    for distribution, make in PEERS:
        try:
            peers.append(make(urdf_path, arm))
        except ImportError as error:
            print(f'note: {distribution} not installed, skipped ({error})')
    return peers


# ---------------------------------------------------------------------------------------------
# Inputs, timing and checks
# ---------------------------------------------------------------------------------------------

def tool_down_joints(rng: np.random.Generator, count: int) -> np.ndarray:
    """Random joints (count, 5) with q1 + q2 + q3 = pi/2 (tool down), q3 wrapped, roll 0."""
    q = rng.uniform(-math.pi, math.pi, (count, 5))
    q[:, 3] = np.mod(TOOL_DOWN_PITCH - q[:, 1] - q[:, 2] + math.pi, 2 * math.pi) - math.pi
    q[:, 4] = 0.0
    return q


def per_call(function: Callable[[], object], number: int, repeat: int) -> float:
    """Median seconds per call of ``function()`` over ``repeat`` timeit runs of ``number``."""
    return statistics.median(timeit.repeat(function, number=number, repeat=repeat)) / number


def median_run(function: Callable[[], object], runs: int) -> float:
    """Median seconds of ``runs`` calls of ``function()``."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def solve_each(solve: Callable, positions: np.ndarray, poses: np.ndarray,
               repeat: int = 1) -> tuple[list, np.ndarray]:
    """Answers of ``solve(position, pose)`` per target and the seconds of every call."""
    answers, times = [None] * len(positions), []
    gc.disable()
    try:
        for _ in range(repeat):
            for index, (position, pose) in enumerate(zip(positions, poses)):
                start = time.perf_counter()
                answers[index] = solve(position, pose)
                times.append(time.perf_counter() - start)
    finally:
        gc.enable()
    return answers, np.array(times)


def position_error(q: np.ndarray, target: np.ndarray, arm: ArmConfig) -> float:
    """Tool position error [m] of joints q by our FK; inf for a missing or non-finite answer."""
    if q is None or not np.all(np.isfinite(q)):
        return math.inf
    return float(np.linalg.norm(fk_base_to_tool(q, arm)[:3, 3] - target))


def success_and_max(errors: np.ndarray) -> tuple[float, float]:
    """Share of errors within SUCCESS_TOLERANCE and the largest error."""
    return float(np.mean(errors <= SUCCESS_TOLERANCE)), float(np.max(errors))


def fk_difference(fk: Callable[[np.ndarray], np.ndarray], q: np.ndarray,
                  reference: np.ndarray) -> float:
    """Largest pose element difference of ``fk`` from reference poses (N, 4, 4) over q (N, 5)."""
    return float(max(np.max(np.abs(np.asarray(fk(row)) - ref)) for row, ref in zip(q, reference)))


def check_batch(result, targets: np.ndarray, arm: ArmConfig) -> tuple[float, float]:
    """Success share and max error of ik_batch's answers: every valid branch through our FK."""
    ok, worst = np.zeros(len(targets), dtype=bool), 0.0
    for start in range(0, len(targets), CHECK_CHUNK):
        rows = slice(start, start + CHECK_CHUNK)
        valid = result.valid[rows]
        wanted = np.broadcast_to(targets[rows, None], valid.shape + (3,))[valid]
        reached = fk_base_to_tool_batch(result.solutions[rows][valid], arm)[:, :3, 3]
        errors = np.full(valid.shape, np.inf)
        errors[valid] = np.linalg.norm(reached - wanted, axis=1)
        solved = valid.any(axis=1)
        ok[rows] = solved & np.where(valid, errors <= SUCCESS_TOLERANCE, True).all(axis=1)
        worst = max(worst, float(np.max(errors, where=valid, initial=0.0)))
        if not solved.all():
            worst = math.inf
    return float(np.mean(ok)), worst


# ---------------------------------------------------------------------------------------------
# The benchmark
# ---------------------------------------------------------------------------------------------

class Inputs(NamedTuple):
    """The seeded inputs shared by every implementation."""

    q_one: np.ndarray        # (5,) joints of the single FK rows
    q_check: np.ndarray      # (FK_CHECKS + 1, 5) zero and random joints for the FK comparison
    fk_check: np.ndarray     # (FK_CHECKS + 1, 4, 4) our poses of q_check
    targets: np.ndarray      # (BATCH_SIZE, 3) tool-down targets; the first IK_TARGETS: single IK
    poses: np.ndarray        # (IK_TARGETS, 4, 4) the tool-down poses of those first targets
    q_batch: np.ndarray      # (BATCH_SIZE, 5) random joints of the batched FK rows


def make_inputs(arm: ArmConfig) -> Inputs:
    """Draw every input from one seeded generator."""
    rng = np.random.default_rng(SEED)
    q_one = rng.uniform(-math.pi, math.pi, 5)
    q_check = np.vstack((np.zeros(5), rng.uniform(-math.pi, math.pi, (FK_CHECKS, 5))))
    target_poses = fk_base_to_tool_batch(tool_down_joints(rng, BATCH_SIZE), arm)
    return Inputs(q_one, q_check, np.array([fk_base_to_tool(q, arm) for q in q_check]),
                  target_poses[:, :3, 3].copy(), target_poses[:IK_TARGETS].copy(),
                  rng.uniform(-math.pi, math.pi, (BATCH_SIZE, 5)))


def fk_rows(arm: ArmConfig, peers: list[Peer], inputs: Inputs) -> list[Row]:
    """Single FK: ours, the seed product and each peer."""
    seed_check = np.array([fk_seed_product(q, arm) for q in inputs.q_check])
    seed_difference = float(np.max(np.abs(seed_check - inputs.fk_check)))
    rows = [
        Row(FK_SINGLE, 'ours fk_base_to_tool',
            per_call(lambda: fk_base_to_tool(inputs.q_one, arm), FK_NUMBER, FK_REPEAT), None,
            seed_difference, ours=True),
        Row(FK_SINGLE, 'ours fk_seed_product (reference)',
            per_call(lambda: fk_seed_product(inputs.q_one, arm), FK_NUMBER, FK_REPEAT), None,
            seed_difference),
    ]
    for peer in peers:
        rows.append(Row(FK_SINGLE, peer.name,
                        per_call(lambda: peer.fk(inputs.q_one), FK_NUMBER, FK_REPEAT), None,
                        fk_difference(peer.fk, inputs.q_check, inputs.fk_check)))
    return rows


def ik_rows(arm: ArmConfig, peers: list[Peer], inputs: Inputs) -> tuple[list[Row], list[Row]]:
    """Single IK rows (ours best, peers, ours all branches) and the peers' batched (loop) rows."""
    positions, poses = inputs.targets[:IK_TARGETS], inputs.poses
    results, times = solve_each(lambda p, _: ik(p, arm, all_branches=False), positions, poses,
                                IK_REPEAT)
    errors = np.array([position_error(r.best if r.ok else None, p, arm)
                       for r, p in zip(results, positions)])
    rows = [Row(IK_BEST, 'ours ik(all_branches=False)', float(np.median(times)),
                *success_and_max(errors), ours=True)]
    loops = []
    for peer in peers:
        for label, solve in peer.solvers:
            answers, times = solve_each(solve, positions, poses)
            errors = np.array([position_error(q, p, arm) for q, p in zip(answers, positions)])
            rows.append(Row(IK_BEST, label, float(np.median(times)), *success_and_max(errors)))
            loops.append(rows[-1]._replace(operation=IK_BATCH, seconds=float(np.mean(times)),
                                           implementation=f'{label} loop N={IK_TARGETS}'))
    results, times = solve_each(lambda p, _: ik(p, arm), positions, poses, IK_REPEAT)
    errors = np.array([max((position_error(s.q, p, arm) for s in r.solutions), default=math.inf)
                       for r, p in zip(results, positions)])
    rows.append(Row(IK_ALL, 'ours ik()', float(np.median(times)), *success_and_max(errors),
                    ours=True))
    return rows, loops


def batch_rows(arm: ArmConfig, peers: list[Peer], inputs: Inputs) -> list[Row]:
    """Batched FK (ours on BATCH_SIZE, peers on PEER_FK_BATCH) and our batched IK."""
    sample = inputs.q_batch[:FK_CHECKS]
    reference = np.array([fk_base_to_tool(q, arm) for q in sample])
    seconds = median_run(lambda: fk_base_to_tool_batch(inputs.q_batch, arm), BATCH_RUNS)
    rows = [Row(FK_BATCH, f'ours fk_base_to_tool_batch N={BATCH_SIZE}', seconds / BATCH_SIZE,
                None, float(np.max(np.abs(fk_base_to_tool_batch(sample, arm) - reference))),
                ours=True)]
    for peer in peers:
        q_peer = inputs.q_batch[:PEER_FK_BATCH]
        seconds = median_run(lambda: peer.fk_batch(q_peer), PEER_BATCH_RUNS)
        rows.append(Row(FK_BATCH, f'{peer.fk_batch_name} N={PEER_FK_BATCH}',
                        seconds / PEER_FK_BATCH, None,
                        float(np.max(np.abs(peer.fk_batch(sample) - reference)))))
    result = ik_batch(inputs.targets, arm)
    seconds = median_run(lambda: ik_batch(inputs.targets, arm), BATCH_RUNS)
    rows.append(Row(IK_BATCH, f'ours ik_batch N={BATCH_SIZE}', seconds / BATCH_SIZE,
                    *check_batch(result, inputs.targets, arm), ours=True))
    return rows


def measure(arm: ArmConfig, peers: list[Peer]) -> list[Row]:
    """Time and check every operation of ours and the peers; rows in table order."""
    inputs = make_inputs(arm)
    rows = fk_rows(arm, peers, inputs)
    single_ik, peer_loops = ik_rows(arm, peers, inputs)
    return rows + single_ik + batch_rows(arm, peers, inputs) + peer_loops


# ---------------------------------------------------------------------------------------------
# Output
# ---------------------------------------------------------------------------------------------

def header(peers: list[Peer]) -> str:
    """Python, numpy, BLAS and thread settings, and the peers' versions."""
    blas = np.show_config(mode='dicts').get('Build Dependencies', {}).get('blas', {})
    env = ', '.join(f'{key}={os.environ.get(key, "unset")}' for key in (
        'OPENBLAS_CORETYPE', 'OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'))
    lines = [
        f'python {platform.python_version()}, numpy {np.__version__} '
        f'(BLAS {blas.get("name", "?")} {blas.get("version", "?")}), '
        f'{os.cpu_count()} CPUs; batched calls: {os.cpu_count()} threads x {CHUNK_ROWS} rows',
        env + ', load average ' + ' '.join(f'{load:.2f}' for load in os.getloadavg()),
    ]
    try:
        from threadpoolctl import threadpool_info
        lines.append('BLAS threads: ' + ', '.join(
            f'{pool["internal_api"]} {pool["num_threads"]}' for pool in threadpool_info()))
    except ImportError:
        pass
    versions = []
    for distribution, _ in PEERS:
        try:
            versions.append(f'{distribution} {importlib.metadata.version(distribution)}')
        except importlib.metadata.PackageNotFoundError:
            versions.append(f'{distribution} (not installed)')
    lines.append('peers: ' + ', '.join(versions) + f' ({len(peers)} loaded)')
    return '\n'.join(lines)


def goal(row: Row) -> str:
    """Our goal for the row's operation and whether the row meets it."""
    limit, text = TIME_GOALS[row.operation]
    parts = [f'{text} {"met" if row.seconds <= limit else "NOT met"}']
    if row.success is not None:
        accurate = row.success == 1.0 and row.max_error <= ACCURACY_GOAL
        parts.append(f'100% <= {ACCURACY_GOAL:g} m {"met" if accurate else "NOT met"}')
    return '; '.join(parts)


def table(rows: list[Row]) -> str:
    """Format the rows as a text table, with the ratio to our row of the same operation."""
    ours = {row.operation: row.seconds for row in rows if row.ours}
    lines = [f'{"operation":<27}{"implementation":<36}{"us/item":>10}{"items/s":>10}'
             f'{"ratio":>9}{"success":>9}{"max err":>10}  goal (ours)']
    for row in rows:
        success = '-' if row.success is None else f'{100 * row.success:.1f}%'
        lines.append(
            f'{row.operation:<27}{row.implementation:<36}{1e6 * row.seconds:>10.3f}'
            f'{1 / row.seconds:>10.3g}{row.seconds / ours[row.operation]:>9.3g}{success:>9}'
            f'{row.max_error:>10.2g}  {goal(row) if row.ours else ""}'.rstrip())
    return '\n'.join(lines)


def main() -> None:
    """Run the kinematics benchmark and print its header and table."""
    start = time.perf_counter()
    arm = default_config()
    print('== Kinematics benchmark (bench/kinematics_bench.py) ==')
    with tempfile.TemporaryDirectory() as folder:
        urdf_path = str(pathlib.Path(folder) / 'arm.urdf')
        pathlib.Path(urdf_path).write_text(arm_urdf(arm))
        peers = load_peers(urdf_path, arm)
        print(header(peers))
        rows = measure(arm, peers)
    print(table(rows))
    print('ratio: time per item / ours (> 1: slower). FK max err: largest pose element '
          'difference from ours (ours: from fk_seed_product).\n'
          f'IK success: tool position error by our FK <= {SUCCESS_TOLERANCE:g} m (peers solve '
          'position only; their batched IK is the loop of single calls).\n'
          f'Took {time.perf_counter() - start:.0f} s.')


if __name__ == '__main__':
    main()
