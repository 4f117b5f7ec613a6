"""The simulation core without ROS: both plants, controllers, per-joint modes, stops, noise."""

import math

from arm_kinematics.core.config import ConfigError, default_config
from arm_kinematics.core.inertials import nominal_inertials
from arm_kinematics.dynamics.faults import PublishFaults
from arm_kinematics.dynamics.per_joint import ArmDynamics, load_dynamics
from arm_kinematics.dynamics.report import format_ground_truth
from arm_kinematics.dynamics.rigid_body import load_true_inertials
from arm_kinematics.dynamics.simulation import (
    ArmSimulation, CommandError, computed_torque_gains, ControlMode, DEFAULT_PLANT_MODEL,
    load_plant_model, NATURAL_FREQUENCY_RAD_S, Noise, PER_JOINT, PLANT_MODELS, RIGID_BODY,
    Trajectory)
import numpy as np
import pytest

ARM = default_config()
NAMES = list(ARM.joint_names)
DYNAMICS = load_dynamics()
INERTIALS = load_true_inertials()
I, B = np.array(DYNAMICS.inertia), np.array(DYNAMICS.damping)
GC, GS = np.array(DYNAMICS.gravity_cos), np.array(DYNAMICS.gravity_sin)
EFFORT = np.array(ARM.effort)
SETTLED_RAD = 1e-3                 # the settling tolerance [rad]
# Time to settle after the reference reaches the target (lag 2 v / wn, then ~9 / wn) [s].
SETTLE_S = 0.6
# An arm whose joints turn freely, for runs long enough to reach terminal velocity.
FREE_ARM = ARM.replace(lower=(-1e3,) * 5, upper=(1e3,) * 5)
BASE_YAW, SHOULDER, ELBOW, WRIST_PITCH, WRIST_ROLL = range(5)
WN = NATURAL_FREQUENCY_RAD_S


def gravity(q):
    """G(q) of the packaged per-joint dynamics, written out here independently [N m]."""
    return GC * np.cos(q) + GS * np.sin(q)


def simulation(arm=ARM, model=RIGID_BODY, **kwargs):
    kwargs.setdefault('dynamics', DYNAMICS)
    return ArmSimulation(arm, model=model, **kwargs)


both_plants = pytest.mark.parametrize('model', PLANT_MODELS)


def test_the_packaged_plants_and_the_derivations_shoulder():
    assert load_plant_model() == RIGID_BODY == DEFAULT_PLANT_MODEL
    assert load_true_inertials() == nominal_inertials()          # the truth is the nominal arm
    # per_joint: I, B as doc/derivation.md's plant; the holding torque negative (the sign
    # physics gives: the arm tips down at positive angles), of doc/derivation.md's magnitude.
    assert DYNAMICS.inertia[SHOULDER] == 0.052 and DYNAMICS.damping[SHOULDER] == 0.08
    assert gravity(np.zeros(5))[SHOULDER] == pytest.approx(-0.882)
    rigid = simulation()
    assert rigid.gravity(np.zeros(5))[SHOULDER] == pytest.approx(-0.882, rel=1e-8)
    assert rigid.plant.mass_matrix(np.zeros(5))[SHOULDER, SHOULDER] == pytest.approx(
        0.052051, rel=1e-8)


def test_an_unknown_plant_is_refused():
    with pytest.raises(ConfigError, match='dynamics.model must be one of rigid-body, '
                                          "per-joint, got 'urdf'"):
        simulation(model='urdf')


def test_a_plant_is_named_in_either_spelling():
    assert simulation(model='rigid_body').model == RIGID_BODY == 'rigid-body'
    assert simulation(model='per_joint').model == PER_JOINT == 'per-joint'
    assert type(simulation(model='Per_Joint').plant) is type(simulation(model=PER_JOINT).plant)


@both_plants
def test_an_effort_command_gives_the_models_acceleration_at_the_next_step(model):
    rng = np.random.default_rng(0)
    sim = simulation(FREE_ARM, model)
    for _ in range(200):
        q0, qd0 = rng.uniform(-2.0, 2.0, 5), rng.uniform(-1.0, 1.0, 5)
        tau = rng.uniform(-1.0, 1.0, 5) * EFFORT
        sim.set_state(q0, qd0)
        sim.command_efforts(tau)
        sim.step()
        qdd = (sim.qd - qd0) / sim.dt
        if model == PER_JOINT:
            np.testing.assert_allclose(qdd, (tau - B * qd0 - gravity(q0)) / I, rtol=0,
                                       atol=1e-6)
        else:       # the equation of motion holds with the measured acceleration
            np.testing.assert_allclose(sim.plant.inverse_dynamics(q0, qd0, qdd)
                                       + sim.plant.damping * qd0, tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(sim.q, q0 + sim.dt * sim.qd, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(sim.effort, tau)


@both_plants
def test_an_arm_held_still_stays_exactly_still_and_publishes_its_gravity_torque(model):
    rng = np.random.default_rng(1)
    sim = simulation(model=model)
    for q0 in rng.uniform(-2.5, 2.5, (5, 5)):
        sim.set_state(q0)
        sim.run_for(1.0)
        np.testing.assert_array_equal(sim.q, q0)
        np.testing.assert_array_equal(sim.qd, np.zeros(5))
        np.testing.assert_array_equal(sim.effort, sim.gravity(q0))
        assert sim.mode is ControlMode.POSITION


def test_holding_the_gravity_torque_keeps_every_joint_still():
    q0 = np.array([0.3, 0.7, -0.4, 1.0, 0.2])
    sim = simulation(model=PER_JOINT)
    sim.set_state(q0)
    sim.command_efforts(gravity(q0))
    sim.run_for(10.0)
    np.testing.assert_allclose(sim.q, q0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sim.qd, 0.0, rtol=0, atol=1e-12)
    # The rigid body hanging straight down (stable): the rounding of g(q) stays rounding.
    q0 = np.array([0.3, math.pi / 2, 0.0, 0.0, 0.2])
    rigid = simulation()
    rigid.set_state(q0)
    rigid.command_efforts(rigid.gravity(q0))
    rigid.run_for(10.0)
    np.testing.assert_allclose(rigid.q, q0, rtol=0, atol=1e-12)


@both_plants
def test_with_zero_torque_the_arm_falls_towards_positive_angles(model):
    sim = simulation(model=model)
    sim.command_efforts(np.zeros(5))
    sim.run_for(0.05)
    for joint in (SHOULDER, ELBOW, WRIST_PITCH):
        assert sim.q[joint] > 0.0 and sim.qd[joint] > 0.0, (joint, sim.q)


@both_plants
@pytest.mark.parametrize('joint, tau', [(BASE_YAW, 0.1), (WRIST_ROLL, -0.02)])
def test_a_constant_torque_on_one_joint_reaches_the_terminal_velocity(model, joint, tau):
    """
    Base yaw and wrist roll under effort, the other joints held.

    No gravity on them and an inertia the held arm keeps constant, so qd -> tau / B as
    1 - exp(-B t / I).
    """
    sim = simulation(FREE_ARM, model)
    sim.command_efforts([tau], joints=[NAMES[joint]])
    assert sim.mode is ControlMode.MIXED and sim.modes[joint] is ControlMode.EFFORT
    inertia = sim.plant.mass_matrix(sim.q)[joint, joint]
    damping = sim.plant.damping[joint]
    time_constant = inertia / damping
    sim.run_for(time_constant)
    terminal = tau / damping
    assert sim.qd[joint] == pytest.approx(terminal * (1 - math.exp(-1)), rel=1e-2)
    sim.run_for(30 * time_constant)
    assert sim.qd[joint] == pytest.approx(terminal, rel=1e-9)
    held = [j for j in range(5) if j != joint]
    np.testing.assert_allclose(sim.q[held], 0.0, atol=1e-12)     # the others stayed put


@both_plants
def test_coulomb_friction_holds_below_its_level_and_slows_the_terminal_velocity(model):
    sticky = {'dynamics': ArmDynamics(**{**vars(DYNAMICS), 'coulomb': (0.02,) * 5}),
              'inertials': INERTIALS.replace(friction=(0.02,) * 5)}
    sim = simulation(FREE_ARM, model, **sticky)
    sim.command_efforts([0.015], joints=['base_yaw'])     # below Fc: stuck
    sim.run_for(1.0)
    assert sim.q[BASE_YAW] == 0.0 and sim.qd[BASE_YAW] == 0.0
    sim.command_efforts([0.1], joints=['base_yaw'])
    damping = sim.plant.damping[BASE_YAW]
    sim.run_for(30 * sim.plant.mass_matrix(sim.q)[BASE_YAW, BASE_YAW] / damping)
    assert sim.qd[BASE_YAW] == pytest.approx((0.1 - 0.02) / damping, rel=1e-9)
    sim.command_efforts([0.0], joints=['base_yaw'])      # friction brings it to rest, and it stays
    sim.run_for(2.0)
    assert sim.qd[BASE_YAW] == 0.0
    # Every joint under effort, none moving: each load within Fc, so nothing moves at all.
    sim.set_state(np.zeros(5))
    sim.command_efforts(sim.gravity(np.zeros(5)) + 0.015)
    sim.run_for(1.0)
    np.testing.assert_array_equal(sim.qd, np.zeros(5))


@both_plants
def test_a_stuck_joint_is_held_by_one_solve_exactly_as_the_sweeps_hold_it(model):
    """
    The fast path gives the friction problem's unique answer, as the sweeps do.

    Last step's stuck joints held by one linear solve: at every step of stick-slip motion
    where it answers, the answer equals the sweeps'.
    """
    sticky = {'dynamics': ArmDynamics(**{**vars(DYNAMICS), 'coulomb': (0.02,) * 5}),
              'inertials': INERTIALS.replace(friction=(0.02,) * 5)}
    sim = simulation(FREE_ARM, model, **sticky)
    checked = 0
    fast, sweeps = sim._held_as_before, sim._friction_by_sweeps

    def both(inverse_mass, qd_free, slide):
        nonlocal checked
        stuck = sim._stuck.copy()
        held = fast(inverse_mass, qd_free, slide)
        if held is not None:
            sim._stuck[:] = stuck
            np.testing.assert_allclose(held, sweeps(inverse_mass, qd_free), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(sim._stuck, stuck)
            checked += 1
        return held

    sim._held_as_before = both
    for step, effort in enumerate(np.linspace(-0.05, 0.05, 11)):
        base = sim.gravity(sim.q)
        sim.command_efforts(base + effort * np.array([1.0, 0.3, 0.6, 0.9, 0.2]))
        sim.run_for(0.05)
    assert checked > 100


@pytest.mark.parametrize('bad', [True, np.bool_(True), '300', None],
                         ids=['bool', 'numpy bool', 'string', 'None'])
def test_gains_and_the_physics_rate_must_be_numbers_not_bools_or_strings(bad):
    with pytest.raises(ValueError, match=r'natural frequency must be a number \[rad/s\]'):
        computed_torque_gains(bad)
    with pytest.raises(ValueError, match=r'physics_rate must be a number \[Hz\]'):
        simulation(physics_rate=bad)
    with pytest.raises(ValueError, match='natural frequency must be a number'):
        simulation(natural_frequency=bad)


def test_numpy_scalar_gains_and_physics_rate_are_taken_as_plain_floats():
    kp, kd = computed_torque_gains(np.float32(WN))
    assert (kp, kd) == (WN ** 2, 2 * WN) and type(kp) is float and type(kd) is float
    assert computed_torque_gains(np.int64(30)) == (900.0, 60.0)
    sim = simulation(physics_rate=np.float32(500.0))
    assert type(sim.physics_rate) is float and sim.physics_rate == 500.0 and sim.dt == 0.002


def test_gains_are_critically_damped():
    kp, kd = computed_torque_gains()
    assert kp == WN ** 2 and kd == 2 * WN
    assert kd == pytest.approx(2 * math.sqrt(kp))          # damping ratio 1
    with pytest.raises(ValueError, match='natural frequency'):
        computed_torque_gains(0.0)
    with pytest.raises(ValueError, match='too high'):
        simulation(natural_frequency=1000.0)


@both_plants
def test_a_small_step_settles_without_overshoot(model):
    """A step inside one reference move: the error decays as (1 + wn t) exp(-wn t)."""
    sim = simulation(model=model)
    step = np.full(5, 1e-3)
    sim.command_positions(step)
    errors = []
    for _ in range(1000):
        sim.step()
        errors.append(step - sim.q)
    errors = np.array(errors)
    assert np.all(errors > -1e-9)                              # no overshoot
    t = 0.5
    expected = (1 + WN * t) * math.exp(-WN * t)
    np.testing.assert_allclose(errors[int(t / sim.dt) - 1] / step, expected, atol=0.02)


@both_plants
def test_position_commands_settle_within_a_milliradian_under_the_speed_limit(model):
    rng = np.random.default_rng(1)
    sim = simulation(model=model)
    for _ in range(5):
        target = rng.uniform(ARM.lower, ARM.upper) * 0.9
        start = sim.q.copy()
        distance = np.abs(target - start)
        sim.command_positions(target)
        fastest, overshoot = np.zeros(5), np.zeros(5)
        for _ in range(int((np.max(distance / ARM.velocity) + SETTLE_S) * sim.physics_rate)):
            sim.step()
            fastest = np.maximum(fastest, np.abs(sim.qd))
            overshoot = np.maximum(overshoot, np.sign(target - start) * (sim.q - target))
        assert np.all(np.abs(sim.q - target) < SETTLED_RAD), sim.q - target
        assert np.all(overshoot <= 1e-9), overshoot
        assert np.all(fastest <= np.array(ARM.velocity))
        assert np.all(np.abs(sim.effort) <= EFFORT)
        sim.run_for(1.0)
        assert np.all(np.abs(sim.q - target) < SETTLED_RAD)   # and it stays


@both_plants
def test_effort_is_saturated_at_the_limit_and_published_as_applied(model):
    weak = ARM.replace(effort=(10.0, 1.2, 6.0, 3.0, 1.0))
    sim = simulation(weak, model)
    sim.command_positions([0.0, -1.5, 0.0, 0.0, 0.0])
    applied = []
    for _ in range(3000):
        sim.step()
        applied.append(sim.effort[SHOULDER])
    assert max(np.abs(applied)) == 1.2
    assert sim.q[SHOULDER] == pytest.approx(-1.5, abs=SETTLED_RAD)


@both_plants
def test_position_limits_are_hard_stops(model):
    narrow = ARM.replace(lower=(-1.0,) * 5, upper=(0.5,) * 5)
    sim = simulation(narrow, model)
    sim.command_efforts([1.0, -EFFORT[1], 1.0, 1.0, -1.0])     # full torque towards a limit
    sim.run_for(3.0)
    np.testing.assert_array_equal(sim.q, [0.5, -1.0, 0.5, 0.5, -1.0])
    np.testing.assert_array_equal(sim.qd, np.zeros(5))
    sim.command_efforts(sim.gravity(sim.q) + [-0.2, 0.5, -0.5, -0.2, 0.05])   # and away again
    sim.step(10)
    assert np.all(sim.q > narrow.lower) and np.all(sim.q < narrow.upper)


def test_a_hard_stop_is_an_impulse_on_the_stopped_joint_that_moves_the_others():
    """
    The elbow runs into its stop.

    The velocity change is M^-1 times an impulse on the elbow alone (the others' velocities
    change through the coupled inertia), it only pushes the elbow back, kinetic energy drops
    and the elbow lands on its limit.
    """
    arm = FREE_ARM.replace(upper=(1e3, 1e3, 0.3, 1e3, 1e3))
    sim = simulation(arm)
    q0, qd0 = np.array([0.0, 0.4, 0.2999, -0.3, 0.1]), np.array([0.5, -0.4, 2.0, 1.0, 0.3])
    sim.set_state(q0, qd0)
    sim.command_efforts(np.zeros(5))
    plant = sim.plant
    free = qd0 + sim.dt * plant.forward_dynamics(q0, qd0, -plant.damping * qd0)
    sim.step()
    impulse = plant.mass_matrix(q0) @ (sim.qd - free)
    others = [BASE_YAW, SHOULDER, WRIST_PITCH, WRIST_ROLL]
    np.testing.assert_allclose(impulse[others], 0.0, atol=1e-12)
    assert impulse[ELBOW] < -1e-3                               # pushes the elbow back
    pitch = [SHOULDER, WRIST_PITCH]                              # the others feel it
    assert np.all(np.abs(sim.qd[pitch] - free[pitch]) > 0.1)
    assert sim.q[ELBOW] == 0.3
    assert plant.kinetic_energy(q0, sim.qd) < plant.kinetic_energy(q0, free)
    sim.step()
    assert sim.q[ELBOW] <= 0.3 and sim.qd[ELBOW] <= 0.0


def hermite_trajectory():
    """Three points over 2 s, given in reversed joint order, with velocities."""
    times = [0.5, 1.2, 2.0]
    positions = np.array([[0.2, -0.3, 0.4, 0.1, -0.5], [0.6, 0.1, 0.9, -0.3, 0.4],
                          [0.4, 0.5, 0.5, 0.2, 1.0]])
    velocities = np.array([[0.4, 0.2, 0.5, -0.4, 0.8], [0.1, 0.5, -0.2, 0.3, 0.6],
                           [0.0] * 5])
    return times, positions, velocities


@both_plants
@pytest.mark.parametrize('with_velocities, tolerance', [
    (True, 2e-3),
    # Linear: each knot is a velocity step dv, which a critically damped loop lags by up to
    # dv / (e wn); the largest here is the wrist roll's 2.3 rad/s (0.034 rad).
    (False, 0.035),
])
def test_a_trajectory_is_followed_and_ends_on_its_last_point(model, with_velocities,
                                                             tolerance):
    times, positions, velocities = hermite_trajectory()
    sim = simulation(model=model)
    given = velocities[:, ::-1] if with_velocities else [[]] * 3
    path = sim.command_trajectory(NAMES[::-1], times, positions[:, ::-1], given)
    assert sim.mode is ControlMode.TRAJECTORY
    worst = 0.0
    while sim.time < times[-1]:
        sim.step()
        worst = max(worst, float(np.max(np.abs(sim.q - path.sample(sim.time)[0]))))
    assert worst < tolerance
    for t, p in zip(times, positions):
        np.testing.assert_allclose(path.sample(t)[0], p, atol=1e-12)
    sim.run_for(1.0)
    np.testing.assert_allclose(sim.q, positions[-1], atol=SETTLED_RAD)


def test_trajectory_samples_are_never_views_of_its_knots():
    times, positions, velocities = hermite_trajectory()
    path = Trajectory(np.array(times), positions.copy(), velocities)
    for t in (0.0, 0.5, 0.9, 2.0, 3.0):
        for value in path.sample(t):
            value += 1.0                                  # a caller writing into a sample...
    np.testing.assert_array_equal(path.positions, positions)   # ...leaves the knots alone


def test_hermite_sampling_is_smooth_and_matches_the_given_velocities():
    times, positions, velocities = hermite_trajectory()
    path = Trajectory(np.array(times), positions, velocities)
    for t, v in zip(times[:-1], velocities[:-1]):
        np.testing.assert_allclose(path.sample(t + 1e-9)[1], v, atol=1e-6)
    h = 1e-6
    for t in np.linspace(0.51, 1.99, 25):
        q_minus, q_plus = path.sample(t - h)[0], path.sample(t + h)[0]
        qd, qd_plus, qd_minus = path.sample(t)[1], path.sample(t + h)[1], path.sample(t - h)[1]
        np.testing.assert_allclose((q_plus - q_minus) / (2 * h), qd, atol=1e-6)
        np.testing.assert_allclose((qd_plus - qd_minus) / (2 * h), path.sample(t)[2], atol=1e-3)


def test_with_accelerations_each_segment_is_the_quintic_through_both_ends():
    # A quintic polynomial, given by its values at the knots, is reproduced exactly.
    coefficients = np.array([0.1, -0.5, 2.0, 0.3, -1.2, 0.7])
    times = np.array([0.0, 0.3, 0.7, 1.0])
    powers = np.polynomial.polynomial
    q, qd = powers.Polynomial(coefficients), powers.Polynomial(coefficients).deriv()
    qdd = qd.deriv()
    knots = [np.repeat(f(times)[:, None], 5, axis=1) for f in (q, qd, qdd)]
    path = Trajectory(times, *knots)
    for t in np.linspace(0.01, 0.99, 17):
        for value, f in zip(path.sample(t), (q, qd, qdd)):
            np.testing.assert_allclose(value, f(t), atol=1e-12)


def test_the_simulation_follows_given_accelerations():
    times, positions, velocities = hermite_trajectory()
    sim = simulation()
    accelerations = np.gradient(velocities, times, axis=0)
    path = sim.command_trajectory(NAMES, times, positions, velocities,
                                  accelerations=accelerations)
    for t, a in zip(times[1:-1], accelerations[1:-1]):
        np.testing.assert_allclose(path.sample(t + 1e-12)[2], a, atol=1e-6)


def test_the_wait_for_a_time_optimal_start_holds_the_reference_still():
    """
    A trajectory due 2 s from now whose first point, at rest here, has a jump in acceleration.

    The segment bridging the wait is a cubic: the reference stays put (a quintic through that
    acceleration swung it by about a_0 h^2 / 10, 0.4 rad here), and from the first point on
    the trajectory's own accelerations are followed.
    """
    sim = simulation()
    here = sim.q_ref.copy()
    times = np.array([0.0, 0.1])
    positions = np.array([here, here + 0.5 * 1.0 * 0.1 ** 2])    # 1 rad/s^2 from rest
    velocities = np.array([np.zeros(5), np.full(5, 0.1)])
    accelerations = np.ones((2, 5))
    path = sim.command_trajectory(NAMES, times, positions, velocities, start_time=2.0,
                                  accelerations=accelerations)
    waiting = [path.sample(t) for t in np.linspace(sim.time, 2.0, 101)]
    assert max(np.abs(q - here).max() for q, _, _ in waiting) < 1e-12
    assert max(np.abs(qd).max() for _, qd, _ in waiting) < 1e-12
    np.testing.assert_allclose(path.sample(2.05)[2], 1.0, atol=1e-9)


def test_a_trajectory_stamped_in_the_future_starts_there():
    sim = simulation()
    sim.command_trajectory(NAMES, [1.0], [[0.5] * 5], [[]], start_time=2.0)
    sim.run_for(2.9)
    assert np.all(sim.q < 0.5 - 0.01)
    sim.run_for(1.0)
    np.testing.assert_allclose(sim.q, 0.5, atol=SETTLED_RAD)


# --- per-joint command modes -----------------------------------------------------------------

@both_plants
def test_the_derivations_torque_step_on_the_shoulder_with_the_others_held(model):
    """
    The shoulder under effort (its holding torque + T_I = 1 N m), the rest held.

    The others do not move, and the shoulder's first acceleration is T_I over its effective
    inertia, M_11 + armature (rigid body) or I (per joint).
    """
    sim = simulation(model=model)
    holding = sim.effort[SHOULDER]
    sim.command_efforts([holding + 1.0], joints=['shoulder'])
    assert sim.modes == (ControlMode.POSITION, ControlMode.EFFORT) + (ControlMode.POSITION,) * 3
    sim.step()
    inertia = 0.052051 if model == RIGID_BODY else 0.052
    assert sim.qd[SHOULDER] / sim.dt == pytest.approx(1.0 / inertia, rel=1e-6)
    sim.run_for(0.2)
    assert sim.q[SHOULDER] > 0.0            # +T_I turns it towards positive q: downwards
    held = [BASE_YAW, ELBOW, WRIST_PITCH, WRIST_ROLL]
    np.testing.assert_allclose(sim.q[held], 0.0, atol=1e-9)
    np.testing.assert_allclose(sim.qd[held], 0.0, atol=1e-9)
    # The held joints' torques carry the shoulder's motion (the rigid body couples them).
    coupled = np.abs(sim.effort[held] - sim.gravity(sim.q)[held])
    assert (np.max(coupled) > 1e-3) == (model == RIGID_BODY)
    # Back under position control, from where the shoulder is: it comes to rest there.
    sim.command_positions([sim.q[SHOULDER]], joints=['shoulder'])
    assert sim.mode is ControlMode.POSITION
    sim.run_for(1.0)
    assert abs(sim.qd[SHOULDER]) < 1e-6


@pytest.mark.parametrize('effort_joints', [['shoulder'], ['shoulder', 'wrist_pitch'],
                                           ['base_yaw', 'elbow', 'wrist_roll']])
def test_the_held_joints_torques_are_the_coupled_models(effort_joints):
    """Under the torques published, the forward dynamics keep the held joints still."""
    rng = np.random.default_rng(2)
    sim = simulation(FREE_ARM)
    for _ in range(20):
        q0, qd0 = rng.uniform(-2.0, 2.0, 5), np.zeros(5)
        sim.set_state(q0, qd0)
        sim.command_efforts(rng.uniform(-0.3, 0.3, len(effort_joints)), joints=effort_joints)
        sim.step()
        qdd = sim.plant.forward_dynamics(q0, qd0, sim.effort)
        np.testing.assert_allclose(qdd, sim.qd / sim.dt, atol=1e-9)
        held = [i for i, n in enumerate(NAMES) if n not in effort_joints]
        np.testing.assert_allclose(qdd[held], 0.0, atol=1e-9)


def test_a_partial_position_command_leaves_the_other_joints_under_their_trajectory():
    sim = simulation()
    sim.command_trajectory(NAMES, [1.0, 2.0], [[0.3] * 5, [0.6] * 5], [[], []])
    sim.run_for(0.5)
    sim.command_positions([-0.2], joints=['elbow'])
    assert sim.mode is ControlMode.MIXED
    assert sim.modes[ELBOW] is ControlMode.POSITION and sim.modes[0] is ControlMode.TRAJECTORY
    sim.run_for(2.5)
    np.testing.assert_allclose(sim.q, [0.6, 0.6, -0.2, 0.6, 0.6], atol=SETTLED_RAD)


def test_moving_the_elbow_loads_the_held_shoulder():
    sim = simulation()
    sim.command_positions([1.0], joints=['elbow'])
    deviation = 0.0
    for _ in range(300):
        sim.step()
        deviation = max(deviation, abs(sim.effort[SHOULDER] - sim.gravity(sim.q)[SHOULDER]))
    assert deviation > 0.01                                # [N m]
    assert abs(sim.q[SHOULDER]) < 1e-12                    # and the shoulder stays put


BAD_COMMANDS = [
    ('command_positions', ([0.0] * 4,), 'length', '4 values, expected 5'),
    ('command_positions', ([0.0, math.nan, 0.0, 0.0, 0.0],), 'not finite', 'not finite'),
    ('command_positions', ([0.0, 0.0, 4.0, 0.0, 0.0],), 'limits', 'elbow 4 outside'),
    ('command_positions', ([4.0], ['elbow']), 'limits', 'elbow 4 outside'),
    ('command_positions', ([0.0, 0.0], ['elbow']), 'length', '2 values, expected 1'),
    ('command_positions', ([0.0], ['gripper']), 'joint names', 'unknown joint(s) gripper'),
    ('command_positions', ([0.0, 0.0], ['elbow', 'elbow']), 'joint names', 'each once'),
    ('command_positions', ([], []), 'joint names', 'one or more joints'),
    ('command_efforts', ([0.0] * 6,), 'length', '6 values, expected 5'),
    ('command_efforts', ([0.0, 0.0, 0.0, math.inf, 0.0],), 'not finite', 'not finite'),
    ('command_efforts', ([0.0, 0.0, 0.0, 0.0, 1.5],), 'limits', 'wrist_roll 1.5 beyond'),
    ('command_efforts', ([1.5], ['wrist_roll']), 'limits', 'wrist_roll 1.5 beyond'),
    ('command_trajectory', (NAMES[:4] + ['gripper'], [1.0], [[0.0] * 5], [[]]), 'joint names',
     'unknown joint(s) gripper'),
    ('command_trajectory', (NAMES[:4], [1.0], [[0.0] * 4], [[]]), 'joint names',
     'needs every joint once'),
    ('command_trajectory', (NAMES, [], [], []), 'empty', 'no points'),
    ('command_trajectory', (NAMES, [1.0, 1.0], [[0.0] * 5] * 2, [[], []]), 'time',
     'strictly increasing'),
    ('command_trajectory', (NAMES, [1.0], [[0.0] * 4], [[]]), 'length', '4 values, expected 5'),
    ('command_trajectory', (NAMES, [1.0], [[0.0, 0.0, 0.0, 0.0, 9.0]], [[]]), 'limits',
     'wrist_roll 9 outside'),
    ('command_trajectory', (NAMES, [1.0], [[0.0] * 5], [[0.0, 0.0, 0.0, 0.0, 9.0]]), 'limits',
     'wrist_roll 9 beyond the speed limits'),
    ('command_trajectory', (NAMES, [1.0, 2.0], [[0.0] * 5] * 2, [[0.0] * 5, []]), 'length',
     '0 values, expected 5'),
    ('command_trajectory', (NAMES, [1.0], [[math.nan] * 5], [[]]), 'not finite', 'not finite'),
    ('command_trajectory', (NAMES, [1.0], [[0.0] * 5], [[]], -5.0), 'time', 'before now'),
]


@pytest.mark.parametrize('method, args, kind, words', BAD_COMMANDS)
def test_bad_commands_are_refused_and_change_nothing(method, args, kind, words):
    sim = simulation()
    sim.command_positions([0.1, 0.2, 0.3, 0.4, 0.5])
    sim.command_efforts([0.1], joints=['wrist_roll'])
    sim.run_for(0.1)
    before = (sim.modes, sim.target.copy(), sim.q.copy(), sim.qd.copy(), sim.q_ref.copy(),
              sim.effort_command.copy())
    with pytest.raises(CommandError) as error:
        getattr(sim, method)(*args)
    assert error.value.kind == kind and words in str(error.value), str(error.value)
    after = (sim.modes, sim.target, sim.q, sim.qd, sim.q_ref, sim.effort_command)
    assert after[0] == before[0]
    for a, b in zip(after[1:], before[1:]):
        np.testing.assert_array_equal(a, b)


def run_scripted(seed):
    """Hold, an effort command, a trajectory and a position command at fixed times, noisy."""
    sim = simulation(noise=Noise(1e-3, 1e-2, 5e-2), seed=seed)
    samples = []

    def run(seconds):
        for _ in range(int(seconds * 100)):
            sim.step(10)
            samples.append(sim.sample())

    run(0.5)
    sim.command_efforts([0.05, -1.0, -0.2, 0.0, 0.01])
    run(0.5)
    sim.command_trajectory(NAMES, [1.0], [[0.3] * 5], [[0.0] * 5])
    run(1.0)
    sim.command_positions([-0.2] * 5)
    run(1.0)
    return samples


def test_the_same_seed_gives_the_same_samples_and_another_seed_does_not():
    first, second, other = run_scripted(7), run_scripted(7), run_scripted(8)
    assert len(first) == len(second) == 300
    for a, b in zip(first, second):
        assert a.time == b.time
        for field in ('position', 'velocity', 'effort'):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(first[-1].position, other[-1].position)


def test_noise_has_the_configured_spread_and_no_bias():
    sim = simulation(noise=Noise(0.01, 0.1, 0.2), seed=3)
    samples = [sim.sample() for _ in range(4000)]
    for field, sigma in (('position', 0.01), ('velocity', 0.1), ('effort', 0.2)):
        values = np.array([getattr(s, field) for s in samples])
        truth = getattr(sim, {'position': 'q', 'velocity': 'qd', 'effort': 'effort'}[field])
        np.testing.assert_allclose(values.std(axis=0), sigma, rtol=0.05)
        np.testing.assert_allclose(values.mean(axis=0), truth, atol=4 * sigma / math.sqrt(4000))


def test_faults_drop_freeze_and_delay():
    faults = PublishFaults(seed=1, drop_fraction=0.5)
    for k in range(2000):
        faults.offer(k * 0.01, k)
    kept = faults.release(math.inf)
    assert 900 < len(kept) < 1100 and faults.dropped == 2000 - len(kept)
    again = PublishFaults(seed=1, drop_fraction=0.5)
    for k in range(2000):
        again.offer(k * 0.01, k)
    assert again.release(math.inf) == kept                      # seeded

    faults = PublishFaults(latency=0.05)
    faults.offer(1.0, 'a')
    assert faults.release(1.04) == [] and faults.release(1.05) == ['a']
    faults.freeze_for(2.0, 0.5)
    faults.offer(2.4, 'frozen')
    faults.offer(2.5, 'b')
    assert faults.release(10.0) == ['b']
    faults.frozen = True
    faults.offer(11.0, 'c')
    assert faults.release(20.0) == []


def test_ground_truth_report_lists_every_joint_the_plant_and_the_gains():
    text = format_ground_truth(DYNAMICS, ARM)
    assert all(name in text for name in NAMES)
    shoulder = next(line for line in text.splitlines() if line.startswith('shoulder'))
    assert shoulder.split()[1:6] == ['0.052', '0.08', '-0.882', '0', '0']
    assert 'Kp = wn^2 = 625' in text
    text = format_ground_truth(DYNAMICS, ARM, inertials=INERTIALS, model=RIGID_BODY)
    assert text.startswith('plant: rigid-body\nrigid-body plant:')
    assert 'per-joint plant (not in use)' in text
    figures = [line.split() for line in text.splitlines() if line.startswith('shoulder ')][0]
    assert [float(v) for v in figures[1:]] == pytest.approx([-0.882, 0.079994, 0.052051])


def test_initial_positions_outside_the_limits_are_refused():
    with pytest.raises(CommandError, match='initial positions: base_yaw 4'):
        simulation(initial_positions=[4.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='physics_rate'):
        simulation(physics_rate=0.0)
