"""
The identification model ``rigid-body``: the whole arm's base parameters (no ROS).

Fitted by :func:`~arm_kinematics.identification.rigid_body.fit_rigid_body` on every joint at
once, on the kinematics of the arm config or a URDF. Its model file entries: ``kinematics``
(each joint's parent, type, axis and placement, so the file predicts without the URDF),
``base_parameters`` (value and stderr of each, by its leading column) and, for a consistent
fit, ``standard_parameters``; on reading, the base parameters are checked against the
kinematics.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

from arm_kinematics.core.config import finite_or_none
from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.identification.model_kind import (
    filter_settings, IdentifiedModel, ModelFileError)
from arm_kinematics.identification.transmission import from_dict, TransmissionError
from arm_kinematics.logs.joint_log import JointLog
import numpy as np
import pinocchio as pin

_JOINT_TYPES = {'JointModelRX': pin.JointModelRX, 'JointModelRY': pin.JointModelRY,
                'JointModelRZ': pin.JointModelRZ, 'JointModelPX': pin.JointModelPX,
                'JointModelPY': pin.JointModelPY, 'JointModelPZ': pin.JointModelPZ}
_UNALIGNED = {'JointModelRevoluteUnaligned': pin.JointModelRevoluteUnaligned,
              'JointModelPrismaticUnaligned': pin.JointModelPrismaticUnaligned}


class RigidBodyModel:
    """The kind ``rigid-body`` (:class:`~arm_kinematics.identification.model_kind.ModelKind`)."""

    name = rb.MODEL_NAME
    summary = "the whole arm's base parameters (every joint)"
    whole_arm = True
    methods = ()
    options = frozenset({'urdf', 'consistent', 'transmission', 'no_bias', 'no_armature'})

    def kinematics(self, arm: Any, urdf: Optional[str] = None) -> pin.Model:
        """Return the kinematics to fit on: the URDF's (ValueError), else the arm config's."""
        return rb.urdf_model(urdf) if urdf else rb.arm_model(arm)

    def fits(self, result: Any) -> bool:
        """Return True for a RigidBodyFit."""
        return isinstance(result, rb.RigidBodyFit)

    def fit(self, log: JointLog, kinematics: Optional[pin.Model] = None, *,
            method: Optional[str] = None, robust: bool = False, consistent: bool = False,
            progress: Optional[Callable[[float], None]] = None,
            **options: Any) -> rb.RigidBodyFit:
        """Fit the whole arm (weighted least squares; ``consistent``: physical links)."""
        options.pop('joints', None)     # the whole arm, always (sysid fit refuses --joints)
        options.pop('coulomb', None)    # friction is always in the model
        return rb.fit_rigid_body(log, kinematics, robust=robust, consistent=consistent,
                                 progress=progress, **options)

    def identified(self, result: rb.RigidBodyFit,
                   kinematics: Optional[pin.Model] = None) -> IdentifiedModel:
        """Return the model of a fit on ``kinematics`` (default: the packaged arm's)."""
        return IdentifiedModel(self.name, result.joint_names, filter_settings(result.settings),
                               fit=result, model=kinematics or rb.arm_model())

    def predict(self, identified: IdentifiedModel, log: JointLog) -> np.ndarray:
        """Return the torques (N, J) [N m] of the base parameters at every sample."""
        return rb.predict_log(identified.fit, log, identified.model)

    def to_file(self, identified: IdentifiedModel) -> dict:
        """Return the model file's kinematics, base and (consistent) standard parameters."""
        fit = identified.fit
        out = {'kinematics': _kinematics(identified.model),
               'base_parameters': [
                   {'column': fit.base.names[c], 'combines': text, 'value': float(v),
                    'stderr': finite_or_none(s)}
                   for c, text, v, s in zip(fit.base.independent, fit.base.describe(),
                                            fit.values, fit.stderr)]}
        if fit.standard is not None:
            out['standard_parameters'] = {n: float(v) for n, v in
                                          zip(fit.base.names, fit.standard)}
        out['drives'] = {       # the regressor's terms and the transmission (issue 18)
            'bias': bool(fit.settings.get('bias', False)),
            'armature': bool(fit.settings.get('armature', True)),
            'friction_velocity': float(fit.settings.get('friction_velocity', 0.0)),
            'transmission': None if fit.transmission is None else fit.transmission.to_dict()}
        return out

    def from_file(self, path: Any, data: dict, names: tuple[str, ...],
                  settings: dict) -> IdentifiedModel:
        """Rebuild the kinematics and the fit of a model file, checked against each other."""
        model = _build(data['kinematics'])
        return IdentifiedModel(self.name, names, settings, model=model,
                               fit=_rigid_fit(path, model, names, settings, data))

    def table(self, result: rb.RigidBodyFit) -> list[str]:
        """Return the base parameters with standard errors, the fit per joint and warnings."""
        consistent = ', physically consistent' if result.standard is not None else ''
        lines = [f'model: {self.name} ({result.method}{consistent}), {result.base.count} base '
                 f'parameters, condition {result.condition:.3g}, {result.samples} samples',
                 *(f'warning: {w}' for w in result.warnings)]
        lines += [f'{joint}: r2 {r2:.6f}, rmse {rmse:.3g} N m'
                  for joint, rmse, r2 in zip(result.joint_names, result.rmse, result.r2)]
        lines.append('base parameters (value ± stderr: combination of standard parameters, '
                     'SI):')
        for k, (text, value, stderr) in enumerate(zip(result.base.describe(), result.values,
                                                      result.stderr)):
            lines.append(f'  base_{k:<3} {value: .6g} ± {stderr:.2g}: {text}')
        terms = rb.drive_report(result)
        if terms:
            lines.append('drives (value, 95 % interval; rotor inertia at the actuator, the '
                         "joints' reflected value beside it):")
        for term in terms:
            low, high = (math.nan if v is None else v for v in term['ci95'])
            line = f'  {term["name"]:<24} {term["value"]: .6g} [{low:.4g}, {high:.4g}]'
            if 'reflected' in term:
                line += ' (reflected: ' + ', '.join(
                    f'{j} {v:.4g}' for j, v in term['reflected'].items()) + ')'
            if not term['alone']:
                line += f', combined: {term["combines"]}'
            lines.append(line)
        return lines

    def torque(self, result: rb.RigidBodyFit, identified: IdentifiedModel, log: JointLog):
        """Return (times, measured, predicted, title, scores): predicted per sample."""
        return (log.times, log.select(identified.joint_names).effort, identified.predict(log),
                f'torque, {self.name} fit (predicted per sample)',
                [f'r2 {r2:.4f}' for r2 in result.r2])


def _kinematics(model: pin.Model) -> list[dict]:
    out = []
    links = rb.link_names(model)
    for i in range(1, model.njoints):
        joint = model.joints[i]
        kind = joint.shortname()
        placement = model.jointPlacements[i]
        entry = {'joint': model.names[i], 'link': links[i - 1], 'parent': int(model.parents[i]),
                 'type': kind,
                 'xyz': [float(v) for v in placement.translation],
                 'rotation': [float(v) for v in placement.rotation.ravel()],
                 'lower': float(model.lowerPositionLimit[i - 1]),
                 'upper': float(model.upperPositionLimit[i - 1])}
        if kind in _UNALIGNED:
            entry['axis'] = [float(v) for v in joint.extract().axis]
        elif kind not in _JOINT_TYPES:
            raise ModelFileError(f'joint {model.names[i]} of type {kind} cannot be saved')
        out.append(entry)
    return out


def _build(kinematics: list) -> pin.Model:
    """Rebuild the kinematic model of a file (inertias do not matter to the regressor)."""
    model = pin.Model()
    lower, upper = [], []
    for entry in kinematics:
        kind = entry['type']
        if kind in _JOINT_TYPES:
            joint = _JOINT_TYPES[kind]()
        elif kind in _UNALIGNED:
            joint = _UNALIGNED[kind](np.array(entry['axis'], dtype=float))
        else:
            raise ModelFileError(f'joint {entry["joint"]}: unknown type {kind!r}')
        placement = pin.SE3(np.array(entry['rotation'], dtype=float).reshape(3, 3),
                            np.array(entry['xyz'], dtype=float))
        index = model.addJoint(int(entry['parent']), joint, placement, str(entry['joint']))
        frame = model.addJointFrame(index, 0)
        model.appendBodyToJoint(index, pin.Inertia.Identity(), pin.SE3.Identity())
        model.addBodyFrame(str(entry['link']), index, pin.SE3.Identity(), frame)
        lower.append(float(entry['lower']))
        upper.append(float(entry['upper']))
    model.lowerPositionLimit, model.upperPositionLimit = np.array(lower), np.array(upper)
    return model


def _rigid_fit(path, model: pin.Model, names: tuple, settings: dict,
               data: dict) -> rb.RigidBodyFit:
    if tuple(model.names[1:]) != names:
        raise ModelFileError(f'{path}: its kinematics are of joints {tuple(model.names[1:])}, '
                             f'its joint_names {names}')
    # a file without drives: no bias, rotor inertias, no transmission (before issue 18)
    drives = data.get('drives') or {}
    try:
        transmission = (None if drives.get('transmission') is None
                        else from_dict(drives['transmission'], f'{path}: drives.transmission'))
        regressor = rb.Regressor(model, transmission, bias=bool(drives.get('bias', False)),
                                 armature=bool(drives.get('armature', True)),
                                 friction_velocity=float(drives.get('friction_velocity', 0.0)))
    except TransmissionError as error:
        raise ModelFileError(str(error)) from None
    settings = {**settings, **regressor.settings()}
    base = rb.base_parameters(regressor)
    entries = data['base_parameters']
    columns = [str(e['column']) for e in entries]
    expected = [base.names[c] for c in base.independent]
    if columns != expected:
        raise ModelFileError(f'{path}: its base parameters ({len(columns)}) are not those of '
                             f'its kinematics ({len(expected)}): written by another version?')
    values = np.array([float(e['value']) for e in entries])
    stderr = np.array([math.nan if e.get('stderr') is None else float(e['stderr'])
                       for e in entries])
    standard = data.get('standard_parameters')
    if standard is not None:
        standard = np.array([float(standard[n]) for n in base.names])
    nan = np.full(len(names), math.nan)
    return rb.RigidBodyFit(names, base, values, stderr, np.diag(stderr ** 2), math.nan, nan,
                           nan, nan, 0, dict(settings), (), standard, regressor.transmission)
