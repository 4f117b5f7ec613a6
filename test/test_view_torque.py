"""The view's torque plot: sysid/torque's arrays taken apart per joint, bad messages refused."""

from arm_kinematics.view.state import torque_series
from arm_kinematics_interfaces.msg import TorqueComparison
import numpy as np


def test_a_torque_comparison_becomes_one_series_per_joint():
    message = TorqueComparison(model='rigid-body', joint_names=['a', 'b'], times=[0.0, 0.1, 0.2],
                               measured=[1.0, 10.0, 2.0, 20.0, 3.0, 30.0],
                               predicted=[1.5, 10.5, 2.5, 20.5, 3.5, 30.5])
    times, columns = torque_series(message)
    np.testing.assert_array_equal(times, [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(columns['a'][0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(columns['b'][1], [10.5, 20.5, 30.5])


def test_arrays_that_do_not_fit_draw_nothing():
    assert torque_series(TorqueComparison(joint_names=['a'], times=[0.0], measured=[1.0, 2.0],
                                          predicted=[1.0])) is None
    assert torque_series(TorqueComparison()) is None
