"""
The identification model ``per-joint``: doc/derivation.md's model, each joint alone (no ROS).

``tau = I qdd + B qd + gc cos q + gs sin q [+ Fc sign(qd)]`` per joint, fitted by
:func:`~arm_kinematics.identification.per_joint.fit_log` (least squares over any motion, or the
derivation's experiments). Its model file entry ``joints`` holds I, B, gc, gs, Fc and the
holding torque per joint (null: not identified).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Optional, Sequence

from arm_kinematics.core.config import finite_or_none
from arm_kinematics.identification.filters import sample_states
from arm_kinematics.identification.model_kind import filter_settings, IdentifiedModel
from arm_kinematics.identification.per_joint import (
    fit_log, FitResult, METHODS, torque_prediction)
from arm_kinematics.logs.joint_log import JointLog
import numpy as np

PER_JOINT_KEYS = ('inertia', 'damping', 'gravity_cos', 'gravity_sin', 'coulomb')


class PerJointModel:
    """The kind ``per-joint`` (:class:`~arm_kinematics.identification.model_kind.ModelKind`)."""

    name = 'per-joint'
    summary = "the derivation's model, each joint alone"
    whole_arm = False
    methods = METHODS
    options = frozenset({'method', 'joints'})

    def kinematics(self, arm: Any, urdf: Optional[str] = None) -> None:
        """Return None: each joint is fitted alone, on no kinematics."""
        return None

    def fits(self, result: Any) -> bool:
        """Return True for a FitResult."""
        return isinstance(result, FitResult)

    def fit(self, log: JointLog, kinematics: Any = None, *, method: Optional[str] = None,
            joints: Optional[Sequence[str]] = None, coulomb: bool = False,
            robust: bool = False, consistent: bool = False,
            progress: Optional[Callable[[float], None]] = None, **options: Any) -> FitResult:
        """Fit each joint of ``joints`` (default: all) by ``method`` (default 'ls')."""
        return fit_log(log, method or METHODS[0], joints=joints, coulomb=coulomb,
                       robust=robust, progress=progress, **options)

    def identified(self, result: FitResult, kinematics: Any = None) -> IdentifiedModel:
        """Return the model of a fit: each joint's values and its holding torque."""
        joints = {}
        for fit in result.joints:
            values = {k: finite_or_none(fit[k].value) if k in fit.parameters else None
                      for k in PER_JOINT_KEYS}
            values['holding_torque'] = finite_or_none(fit.gravity_at[1])
            joints[fit.joint] = values
        return IdentifiedModel(self.name, tuple(joints), filter_settings(result.settings),
                               joints=joints)

    def predict(self, identified: IdentifiedModel, log: JointLog) -> np.ndarray:
        """Return each joint's torque (N, J) [N m]; NaN where no acceleration is formed."""
        settings = identified.settings
        q, qd, qdd = sample_states(log, settings['window'], settings['order'],
                                   settings['gap_factor'])
        out = np.zeros(q.shape)
        for j, joint in enumerate(identified.joint_names):
            values = identified.joints[joint]
            p = {k: (0.0 if v is None else v) for k, v in values.items()}
            if values['gravity_cos'] is None or values['gravity_sin'] is None:
                gravity = p['holding_torque']
            else:
                gravity = p['gravity_cos'] * np.cos(q[:, j]) + p['gravity_sin'] * np.sin(q[:, j])
            out[:, j] = (p['inertia'] * qdd[:, j] + p['damping'] * qd[:, j] + gravity
                         + p['coulomb'] * np.sign(qd[:, j]))
        return out

    def to_file(self, identified: IdentifiedModel) -> dict:
        """Return the model file's ``joints`` entry."""
        return {'joints': identified.joints}

    def from_file(self, path: Any, data: dict, names: tuple[str, ...],
                  settings: dict) -> IdentifiedModel:
        """Read the ``joints`` entry of a model file."""
        joints = {n: {k: _optional(data['joints'][n].get(k))
                      for k in PER_JOINT_KEYS + ('holding_torque',)} for n in names}
        return IdentifiedModel(self.name, names, settings, joints=joints)

    def table(self, result: FitResult) -> list[str]:
        """Return the estimates, a block per joint, with standard errors and warnings."""
        lines = [f'method: {result.method}', *(f'warning: {w}' for w in result.warnings)]
        for fit in result.joints:
            cv = ('' if not math.isfinite(fit.cv_error)
                  else f', cross-validated error {fit.cv_error:.2%} of its RMS')
            lines.append(f'{fit.joint}: r2 {fit.r2:.6f}, rmse {fit.rmse:.3g} N m{cv}, '
                         f'{fit.samples} samples')
            for name, estimate in fit.parameters.items():
                if math.isfinite(estimate.value):
                    lines.append(f'  {name:<12} {estimate.value: .6g} ± {estimate.stderr:.2g}')
                else:
                    lines.append(f'  {name:<12} not identifiable')
            lines += [f'  warning: {w}' for w in fit.warnings]
        return lines

    def torque(self, result: FitResult, identified: IdentifiedModel, log: JointLog):
        """Return (times, measured, predicted, title, scores): filtered as fitted."""
        times, measured, predicted = torque_prediction(result, log)
        return (times, measured, predicted, f'torque, {result.method} fit (filtered as fitted)',
                [f'r2 {fit.r2:.4f}' for fit in result.joints])


def _optional(value) -> Optional[float]:
    return None if value is None else float(value)
