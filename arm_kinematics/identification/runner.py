"""
The identification experiments run sample by sample: what to command now, given what came.

Plain numpy, no ROS and no threads: :class:`ExperimentRunner` is fed each joint state as it
arrives, ``on_sample(t, q, qd, tau)``, and answers a :class:`Step`, the commands to send now (in
order) and the phase labels it announces. :mod:`arm_kinematics.nodes.sysid_node` sends them
over ros2_control's topics; ``test/test_runner.py`` applies them to the simulation directly.
Every wait is on the samples' own stamps, so it runs in real and simulated time alike.

The schedule (:mod:`arm_kinematics.identification.experiments`), from rest where the first
sample finds the arm (the centre):

1. the holds and velocity runs: one trajectory (:class:`TrajectoryCommand`), its windows
   announced as the stream reaches them;
2. twice (T_I one way, then the other): wait until the arm has stood at the centre for half a
   settle_time (their mean effort is the holding torque), claim the stepped joints for the
   effort controller (:class:`ClaimEffortJoints`, with ``claims``: the others stay held;
   answered by :meth:`ExperimentRunner.claimed`), step the torque
   (:class:`EffortCommand`), label the step from the first sample that shows it, hold the
   centre again (:class:`PositionCommand`), give the effort controller back every joint, let
   it brake for return_time;
3. optionally a Fourier excitation, designed from a least-squares fit of (1) (the packaged
   model where the fit has no value) while (2) runs: by ``submit``, which may run it elsewhere
   (the node: a worker thread) and whose future the runner polls at each sample;
4. hold the centre.

It fails (:attr:`ExperimentRunner.reason`) when the arm does not take an effort command within
STEP_RESPONSE_TIMEOUT_S of stream time, does not come to rest within REST_LIMIT_S past a
settle_time, or a plan leaves the limits; :meth:`~ExperimentRunner.stop` (cancel) and
:meth:`~ExperimentRunner.fail` (what only the caller sees: no samples, a refused claim) end it
too. However it ends early, its last step announces the empty phase and tells the arm to hold
where it is. It records every sample (:meth:`~ExperimentRunner.log`, labelled by the phase
windows) and at the end fits both ways (:meth:`~ExperimentRunner.result`); least squares
leaves out each torque step and its braking (from the effort command to the end of
return_time): the arm takes a command between two samples, and a torque jump the samples
cannot place in time biases I by about 10 % at 100 Hz. Times [s], positions [rad], torques
[N m]; vectors (J,) in joint order.
"""

from __future__ import annotations

import bisect
import concurrent.futures
import dataclasses
import enum
import math
from typing import Any, Callable, Generator, Mapping, Optional, Sequence, Union

from arm_kinematics.core.config import ArmConfig
from arm_kinematics.core.monitor import COMMAND_TRANSIT_S, StreamPace
from arm_kinematics.core.names import EFFORT_COMMAND_TOPIC
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics
from arm_kinematics.identification import experiments as ex
from arm_kinematics.identification.excitation import FourierExcitation
from arm_kinematics.identification.per_joint import fit_log, FitResult
from arm_kinematics.logs.joint_log import JointLog, LogError, write_bag
import numpy as np

# Stream time for the arm to show an effort command [s]: a real arm answers in milliseconds;
# the mock in simulated time at 10x gets 0.5 s of wall time for the command to cross DDS.
STEP_RESPONSE_TIMEOUT_S = 5.0
REST_RAD = 2e-3               # at rest: within this of the centre for half a settle_time [rad]
REST_LIMIT_S = 10.0           # stream time allowed past settle_time to come to rest [s]
ALL_JOINTS = ('all',)         # ClaimEffortJoints: give the effort controller every joint back
METHODS = (('experiments', 'experiments'), ('ls', 'least_squares'))   # fit_log's, RunResult's


@dataclasses.dataclass(frozen=True)
class TrajectoryCommand:
    """Follow ``plan`` (joint_trajectory_controller), timed from plan.start in stream time."""

    plan: ex.TrajectoryPlan


@dataclasses.dataclass(frozen=True)
class EffortCommand:
    """Apply ``values`` [N m]: to the claimed joints in joint order, else to every joint."""

    values: np.ndarray


@dataclasses.dataclass(frozen=True)
class PositionCommand:
    """Hold ``values`` [rad] (J,) (forward_position_controller)."""

    values: np.ndarray


@dataclasses.dataclass(frozen=True)
class ClaimEffortJoints:
    """Point the effort controller at ``joints`` (ALL_JOINTS: every joint); then claimed()."""

    joints: tuple[str, ...]


Command = Union[TrajectoryCommand, EffortCommand, PositionCommand, ClaimEffortJoints]


@dataclasses.dataclass(frozen=True)
class Step:
    """What to do now: send ``commands`` in order; ``phases``: the labels announced, in order."""

    commands: tuple[Command, ...] = ()
    phases: tuple[str, ...] = ()


class Status(enum.Enum):
    """How far a run is: going on, or how it ended."""

    RUNNING = 'running'
    SUCCEEDED = 'succeeded'
    STOPPED = 'stopped'           # stop(): what was recorded is still fitted
    FAILED = 'failed'             # the reason says why; nothing is fitted


@dataclasses.dataclass
class Progress:
    """A run's phase and how far it is through its planned schedule, in stream time [s]."""

    phase: str = ex.PHASE_NONE
    start: float = math.nan       # the stamp the schedule starts at
    planned: float = math.nan     # its planned length: estimated, then exact once known
    done: float = 0.0             # the share of it done, 0..1 (it never goes back)
    elapsed: float = 0.0          # since start
    samples: int = 0              # recorded

    def update(self, latest: float, samples: int) -> None:
        """Take the latest stamp [s] and the number of samples recorded."""
        self.samples = samples
        if math.isnan(self.start):
            return
        self.elapsed = latest - self.start
        if self.planned > 0.0:
            self.done = max(self.done, min(1.0, self.elapsed / self.planned))


@dataclasses.dataclass(frozen=True)
class RunResult:
    """A run's answer: both fits (None where one failed), ``stamp`` [s] of the last sample."""

    success: bool
    message: str
    experiments: Optional[FitResult] = None
    least_squares: Optional[FitResult] = None
    stamp: float = math.nan


class RunFailed(Exception):
    """The experiments cannot go on; the message says why."""


def planned_seconds(motion: ex.TrajectoryPlan, settings: ex.ExperimentSettings,
                    excitation: bool) -> float:
    """
    Return the planned length [s] of a run whose holds and velocity runs are ``motion``.

    Each torque step: settle_time at rest, the step, braking and return; the excitation:
    its lead, excitation_seconds (before they are rounded up to whole periods), settling.
    """
    steps = 2.0 * (settings.settle_time + settings.step_time + settings.return_time)
    tail = (settings.lead_time + settings.excitation_seconds + settings.settle_time
            if excitation else 0.0)
    return motion.end - motion.start + steps + tail


def run_now(work: Callable[..., Any], *args: Any) -> concurrent.futures.Future:
    """Run ``work(*args)`` here and now; return its future, done (the default ``submit``)."""
    future: concurrent.futures.Future = concurrent.futures.Future()
    try:
        future.set_result(work(*args))
    except Exception as error:          # the runner fails with it when it takes the result
        future.set_exception(error)
    return future


Wait = Generator[str, None, Any]        # yields what it waits for; returns its answer


class ExperimentRunner:
    """
    The experiments on ``joints`` (names; all of them when empty), sample by sample.

    ``settings`` the schedule; ``excitation``: a Fourier excitation last; ``fit_options``:
    fit_log's keyword options per method ('experiments', 'ls'; least squares' also for the
    excitation's design); ``claims``: the arm has an effort controller whose joints can be
    claimed (else every joint gets an effort command, the others their holding torque);
    ``submit(work, *args)`` runs the excitation's design and returns its future (default: at
    once); ``nominal``: the model the design falls back on (default: the packaged one);
    ``pace``: the stream's (fed by the caller as samples arrive), so that each trajectory starts
    COMMAND_TRANSIT_S of wall time after the latest sample, in stream time (sim time at x10:
    ten times as long; the run waits until it is measured); None: at the latest sample
    (offline, samples fed as fast as they come).
    ValueError naming unknown joints.
    """

    def __init__(self, arm: ArmConfig, settings: ex.ExperimentSettings,
                 joints: Sequence[str] = (), excitation: bool = False, *,
                 fit_options: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 claims: bool = True,
                 submit: Callable[..., concurrent.futures.Future] = run_now,
                 nominal: Optional[ArmDynamics] = None,
                 pace: Optional[StreamPace] = None) -> None:
        self.arm, self.settings, self.excitation = arm, settings, excitation
        self.names = list(arm.joint_names)
        self.joints = list(joints) or self.names
        unknown = [name for name in self.joints if name not in self.names]
        if unknown:
            raise ValueError(f'unknown joint(s) {", ".join(unknown)} (the arm has '
                             f'{", ".join(self.names)})')
        self.moving = np.array([name in self.joints for name in self.names])
        self.fit_options = {method: dict((fit_options or {}).get(method, {}))
                            for method, _ in METHODS}
        self.claims, self.submit, self.nominal = claims, submit, nominal
        self.status, self.reason = Status.RUNNING, ''
        self.progress = Progress()
        self.waiting = 'waiting for a first joint state'   # what the run waits for now
        self.times: list[float] = []
        self.positions: list[np.ndarray] = []
        self.velocities: list[Optional[np.ndarray]] = []
        self.efforts: list[np.ndarray] = []
        self.windows: list[ex.PhaseWindow] = []     # each phase window, once it has ended
        self.excluded: list[ex.PhaseWindow] = []    # left out of least squares
        self._commands: list[Command] = []
        self._phases: list[str] = []
        self._claim_answered = False
        self._pace = pace
        self._script = self._experiments()

    @property
    def finished(self) -> bool:
        """Return whether the run has ended (status not RUNNING)."""
        return self.status is not Status.RUNNING

    @property
    def latest(self) -> float:
        """Return the latest sample's stamp [s] (-inf before the first)."""
        return self.times[-1] if self.times else -math.inf

    # --- input ---------------------------------------------------------------------------------

    def on_sample(self, time: float, position: Sequence[float],
                  velocity: Optional[Sequence[float]], effort: Sequence[float]) -> Step:
        """
        Record one sample (velocity may be None) and return what to do now.

        Stamps must increase strictly (ValueError otherwise); after the end, nothing is
        recorded and nothing done.
        """
        if self.finished:
            return Step()
        if time <= self.latest:
            raise ValueError(f'sample stamped {time!r} s is not after the last, {self.latest!r}')
        self.times.append(float(time))
        self.positions.append(np.array(position, dtype=float))
        self.velocities.append(None if velocity is None else np.array(velocity, dtype=float))
        self.efforts.append(np.array(effort, dtype=float))
        self.progress.update(self.latest, len(self.times))
        return self._advance()

    def claimed(self) -> Step:
        """Take the answer to the last claim (the effort controller drives them); go on."""
        if self.finished:
            return Step()
        self._claim_answered = True
        return self._advance()

    def stop(self, reason: str) -> Step:
        """End the run now (cancelled, shutting down): hold; what was recorded is fitted."""
        return self._end(Status.STOPPED, reason)

    def fail(self, reason: str) -> Step:
        """End the run now for ``reason`` (seen outside: no samples, a refused claim): hold."""
        return self._end(Status.FAILED, reason)

    # --- output --------------------------------------------------------------------------------

    def log(self) -> JointLog:
        """Return the recording so far, labelled by the phase windows (LogError if unusable)."""
        velocity = (np.array(self.velocities) if self.velocities
                    and all(v is not None for v in self.velocities) else None)
        return JointLog(np.array(self.times), tuple(self.names), np.array(self.positions),
                        velocity, np.array(self.efforts),
                        ex.label_samples(self.times, self.windows))

    def result(self, record_path: str = '') -> RunResult:
        """
        Return the ended run's answer: both fits, and the recording written to ``record_path``.

        Failed: success=false with the reason, nothing fitted or written. Stopped: the fits of
        what was recorded, success=false, the message saying why first. ``record_path``: a
        rosbag2 mcap of the whole recording. RuntimeError while the run goes on.
        """
        if not self.finished:
            raise RuntimeError('the run goes on: stop it first')
        if self.status is Status.FAILED:
            return RunResult(False, f'experiments stopped: {self.reason}')
        stopped = (f'experiments stopped: {self.reason}; '
                   if self.status is Status.STOPPED else '')
        try:
            log = self.log()
        except (LogError, ValueError) as error:
            return RunResult(False, f'{stopped or "experiments stopped: "}{error}')
        problems, fits = [], {}
        notes = [f'{len(log)} samples over {log.times[-1] - log.times[0]:.3g} s; least squares '
                 f'leaves out the {len(self.excluded)} torque steps and their braking (a torque '
                 'jump between two samples cannot be placed in time)']
        rest = log.rows(ex.outside(log.times, self.excluded))
        for method, field in METHODS:
            try:
                fits[field] = fit_log(log if method == 'experiments' else rest, method,
                                      joints=self.joints, **self.fit_options[method])
            except (LogError, ValueError) as error:
                problems.append(f'{method}: {error}')
                continue
            notes += [f'{method}: {warning}' for warning in fits[field].warnings]
        if record_path:
            try:
                write_bag(log, record_path)
                notes.append(f'recorded to {record_path}')
            except LogError as error:
                problems.append(str(error))
        return RunResult(not problems and not stopped, stopped + '; '.join(problems + notes),
                         stamp=float(log.times[-1]), **fits)

    # --- the experiments -----------------------------------------------------------------------

    def _advance(self) -> Step:
        """Run the experiments on to their next wait; return what they asked for meanwhile."""
        try:
            self.waiting = next(self._script)
        except StopIteration:
            self.status, self.waiting = Status.SUCCEEDED, ''
        except (RunFailed, ValueError) as error:
            return self._end(Status.FAILED, str(error))
        except Exception as error:          # a bug: answer it (the arm holds), keep serving
            return self._end(Status.FAILED, f'internal error: {type(error).__name__}: {error}')
        return self._flush()

    def _end(self, status: Status, reason: str) -> Step:
        """End the run early: announce no phase, tell the arm to hold where it is."""
        if self.finished:
            return Step()
        self._script.close()
        self.status, self.reason, self.waiting = status, reason, ''
        if self.times:
            self._announce(ex.PHASE_NONE)
            self._send(PositionCommand(np.clip(self.positions[-1], self.arm.lower,
                                               self.arm.upper)))
        return self._flush()

    def _flush(self) -> Step:
        step = Step(tuple(self._commands), tuple(self._phases))
        self._commands, self._phases = [], []
        return step

    def _send(self, command: Command) -> None:
        self._commands.append(command)

    def _announce(self, label: str) -> None:
        """Announce the phase label of the samples from now on."""
        self.progress.phase = label
        self._phases.append(label)

    def _plan_progress(self, start: float, planned: float) -> None:
        """Take the schedule's start and planned length [s] (stream time)."""
        self.progress.start, self.progress.planned = start, planned
        self.progress.update(self.latest, len(self.times))

    def _experiments(self) -> Wait:
        """Run the experiments from the first sample on (see the module docstring), paced."""
        if self._pace is not None:
            yield from self._until(lambda: self._pace.measured, "measuring the stream's pace")
        start, centre = self.latest, self.positions[-1]
        settings = self.settings
        plan = ex.motion_plan(self.arm, centre, self.moving, settings, self._plan_start())
        self._plan_progress(start, planned_seconds(plan, settings, self.excitation))
        yield from self._follow(plan, 'holds and velocity runs')
        if self.excitation:
            design = self.submit(self._design, self.log(), centre)
        for direction in (1.0, -1.0):
            yield from self._torque_step(centre, direction)
        if self.excitation:
            yield from self._until(design.done, 'designing the excitation')
            plan = ex.excitation_plan(design.result(), settings, self._plan_start())
            self._plan_progress(start, plan.end - start)
            yield from self._follow(plan, 'the excitation')
        self._send(PositionCommand(centre))
        self._plan_progress(start, self.latest - start)     # done: all of it

    def _plan_start(self) -> float:
        """Return when a trajectory sent now can start [s, stream time] (class docstring)."""
        return self.latest + (0.0 if self._pace is None else self._pace.lead(COMMAND_TRANSIT_S))

    def _until(self, done: Callable[[], bool], what: str) -> Wait:
        """Wait until ``done()``, re-checked at each sample (and each claim answered)."""
        while not done():
            yield what

    def _after(self, stamp: float, what: str) -> Wait:
        """Wait until the stream reaches ``stamp`` [s]."""
        yield from self._until(lambda: self.latest >= stamp, what)

    def _follow(self, plan: ex.TrajectoryPlan, what: str) -> Wait:
        """Send a trajectory plan and follow it to its end, announcing its phases."""
        self._send(TrajectoryCommand(plan))
        for window in plan.phases:
            yield from self._after(window.begin, what)
            self._announce(window.label)
            yield from self._after(window.end, what)
            self._announce(ex.PHASE_NONE)
            self.windows.append(window)
        yield from self._after(plan.end, what)

    def _torque_step(self, centre: np.ndarray, direction: float) -> Wait:
        """
        From rest at the centre, step the torque, brake, come back.

        Its stretch goes into ``excluded`` from the command on: to the end of the recording
        while it runs (a step cut short is left out whole), then to the end of its return.
        """
        settings = self.settings
        rest = yield from self._at_rest(centre, 'settling before a torque step')
        holding = np.mean(self.efforts[bisect.bisect_left(self.times, rest):], axis=0)
        first = len(self.times)
        command = ex.step_torques(self.arm, holding, self.moving, settings, direction)
        stepped = [name for name, m in zip(self.names, self.moving) if m]
        claimed = yield from self._claim(stepped)
        sent = self.latest
        self.excluded.append(ex.PhaseWindow(ex.PHASE_TORQUE_STEP, sent, math.inf))
        self._send(EffortCommand(command[self.moving] if claimed else command))
        index = yield from self._step_start(first, holding, command, sent)
        window = ex.step_window(self.times[index], settings)
        self._announce(window.label)
        yield from self._after(window.end, 'the torque step')
        self._send(PositionCommand(centre))
        if claimed:
            yield from self._claim(ALL_JOINTS)
        self._announce(ex.PHASE_NONE)
        self.windows.append(window)
        back = window.end + settings.return_time
        yield from self._after(back, 'braking after a torque step')
        self.excluded[-1] = ex.PhaseWindow(ex.PHASE_TORQUE_STEP, sent, back)

    def _at_rest(self, centre: np.ndarray, what: str) -> Wait:
        """
        Wait until the arm has stood at ``centre`` for half a settle_time, at least settle_time.

        Returns the stamp [s] the still stretch starts at. RunFailed when the arm is not at
        rest within REST_LIMIT_S more.
        """
        start, settle = self.latest, self.settings.settle_time
        still = settle / 2.0
        while True:
            now = self.latest
            if now > start + settle + REST_LIMIT_S:
                raise RunFailed(f'the arm did not come to rest at its centre within '
                                f'{settle + REST_LIMIT_S:g} s ({what})')
            if now >= start + settle:
                since = bisect.bisect_left(self.times, now - still)
                if float(np.max(np.abs(np.array(self.positions[since:]) - centre))) < REST_RAD:
                    return now - still
            yield what

    def _claim(self, joints: Sequence[str]) -> Wait:
        """Ask for the effort controller to drive ``joints``; returns False without claims."""
        if not self.claims:
            return False
        self._claim_answered = False
        self._send(ClaimEffortJoints(tuple(joints)))
        yield from self._until(lambda: self._claim_answered, 'setting effort_joints')
        return True

    def _step_start(self, first: int, holding: np.ndarray, command: np.ndarray,
                    sent: float) -> Wait:
        """Wait for the first sample from ``first`` on that shows the step; returns its index."""
        index = first
        while True:
            for index in range(index, len(self.times)):
                if ex.step_started(self.efforts[index], holding, command, self.moving):
                    return index
            index = len(self.times)
            if self.latest > sent + STEP_RESPONSE_TIMEOUT_S:
                raise RunFailed(f'the arm did not take the effort command on '
                                f'{EFFORT_COMMAND_TOPIC} within {STEP_RESPONSE_TIMEOUT_S} s '
                                '(is an effort controller active?)')
            yield 'waiting for the torque step'

    def _design(self, log: JointLog, centre: np.ndarray) -> FourierExcitation:
        """Design the excitation with a model fitted to ``log`` (the nominal one as fallback)."""
        try:
            fit = fit_log(log, 'ls', joints=self.joints, **self.fit_options['ls'])
        except (LogError, ValueError):
            fit = None
        model = ex.model_for_excitation(fit, self.nominal or load_dynamics(), self.names)
        return ex.design_excitation(self.arm, model, centre, self.moving, self.settings)
