"""
Identified models on disk: what ``sysid fit --save`` writes and ``sysid predict`` reads (no ROS).

One YAML file holds everything needed to predict the joint torques of a new log: the model
(``per-joint`` or ``rigid-body``), the joints, the differentiator's settings and the values. A
rigid-body file also holds the kinematics it was fitted on (each joint's parent, type, axis and
placement), so it predicts without the URDF or the arm config, and its base parameters are
checked against that kinematics on loading. Keys (SI units)::

    format: arm_kinematics/identified_model
    version: 1
    model: rigid-body            # or per-joint
    joint_names: [base_yaw, ...]
    filter: {window: 0.2, order: 4, gap_factor: 3.0}
    kinematics:                  # rigid-body: one entry per joint, in joint order
      - {joint: base_yaw, link: base_yaw_link, parent: 0, type: JointModelRZ,
         xyz: [0, 0, 0.1], rotation: [1, 0, 0, 0, 1, 0, 0, 0, 1], lower: -3.14, upper: 3.14}
         # (an unaligned joint also has axis: [x, y, z])
    base_parameters:             # rigid-body: value (stderr) of each, by its leading column
      - {column: base_yaw_link.izz, combines: '...', value: 0.0123, stderr: 1.0e-05}
    standard_parameters: {...}   # rigid-body, consistent fits only
    joints:                      # per-joint: I, B, gc, gs, Fc per joint (null: not identified)
      shoulder: {inertia: 0.052, damping: 0.08, gravity_cos: -0.882, gravity_sin: 0.0,
                 coulomb: null, holding_torque: -0.882}

A file that is not such a model, of another version, or whose kinematics do not give its base
parameters raises :class:`ModelFileError` naming the problem.
"""

from __future__ import annotations

import dataclasses
import math
import pathlib
from typing import Optional

from arm_kinematics.identification import rigid_body as rb
from arm_kinematics.identification.filters import sample_states
from arm_kinematics.identification.per_joint import FitResult
from arm_kinematics.logs.joint_log import JointLog, LogError
import numpy as np
import pinocchio as pin
import yaml

FORMAT = 'arm_kinematics/identified_model'
VERSION = 1
MODELS = ('per-joint', 'rigid-body')
PER_JOINT_KEYS = ('inertia', 'damping', 'gravity_cos', 'gravity_sin', 'coulomb')
_JOINT_TYPES = {'JointModelRX': pin.JointModelRX, 'JointModelRY': pin.JointModelRY,
                'JointModelRZ': pin.JointModelRZ, 'JointModelPX': pin.JointModelPX,
                'JointModelPY': pin.JointModelPY, 'JointModelPZ': pin.JointModelPZ}
_UNALIGNED = {'JointModelRevoluteUnaligned': pin.JointModelRevoluteUnaligned,
              'JointModelPrismaticUnaligned': pin.JointModelPrismaticUnaligned}


class ModelFileError(ValueError):
    """A model file that cannot be read or used, with the reason."""


@dataclasses.dataclass(frozen=True)
class IdentifiedModel:
    """
    A fitted model that predicts joint torques [N m] from a log's motion.

    ``kind`` per-joint or rigid-body; ``settings`` the differentiator's (window [s], order,
    gap_factor). Rigid-body: ``fit`` (base parameters) and ``model`` (its kinematics);
    per-joint: ``joints`` {joint: {PER_JOINT_KEYS..., holding_torque}}.
    """

    kind: str
    joint_names: tuple[str, ...]
    settings: dict
    fit: Optional[rb.RigidBodyFit] = None
    model: Optional[pin.Model] = None
    joints: Optional[dict] = None

    def predict(self, log: JointLog) -> np.ndarray:
        """
        Return the predicted torque (N, J) [N m] at every sample of the log, joint order.

        NaN where the differentiator has no window (segment ends, short segments). LogError
        naming the joints the log lacks.
        """
        missing = [j for j in self.joint_names if j not in log.joint_names]
        if missing:
            raise LogError(f'the model is of joints {", ".join(self.joint_names)}; the log has '
                           f'no {", ".join(missing)}')
        log = log.select(self.joint_names)
        if self.kind == 'rigid-body':
            return rb.predict_log(self.fit, log, self.model)
        q, qd, qdd = sample_states(log, self.settings['window'], self.settings['order'],
                                   self.settings['gap_factor'])
        out = np.zeros(q.shape)
        for j, joint in enumerate(self.joint_names):
            p = {k: (0.0 if v is None else v) for k, v in self.joints[joint].items()}
            if self.joints[joint]['gravity_cos'] is None or self.joints[joint][
                    'gravity_sin'] is None:
                gravity = p['holding_torque']
            else:
                gravity = p['gravity_cos'] * np.cos(q[:, j]) + p['gravity_sin'] * np.sin(q[:, j])
            out[:, j] = (p['inertia'] * qdd[:, j] + p['damping'] * qd[:, j] + gravity
                         + p['coulomb'] * np.sign(qd[:, j]))
        return out


def from_fit(result, model: Optional[pin.Model] = None) -> IdentifiedModel:
    """Return the IdentifiedModel of a fit (a RigidBodyFit with its model, or a FitResult)."""
    if isinstance(result, rb.RigidBodyFit):
        return IdentifiedModel('rigid-body', result.joint_names, _filter(result.settings),
                               fit=result, model=model or rb.arm_model())
    if not isinstance(result, FitResult):
        raise TypeError(f'not a fit: {type(result).__name__}')
    joints = {}
    for fit in result.joints:
        values = {k: _number(fit[k].value) if k in fit.parameters else None
                  for k in PER_JOINT_KEYS}
        values['holding_torque'] = _number(fit.gravity_at[1])
        joints[fit.joint] = values
    return IdentifiedModel('per-joint', tuple(joints), _filter(result.settings), joints=joints)


def save_model(path: str | pathlib.Path, identified: IdentifiedModel) -> None:
    """Write the model file (module docstring)."""
    out = {'format': FORMAT, 'version': VERSION, 'model': identified.kind,
           'joint_names': list(identified.joint_names), 'filter': dict(identified.settings)}
    if identified.kind == 'rigid-body':
        fit, model = identified.fit, identified.model
        out['kinematics'] = _kinematics(model)
        out['base_parameters'] = [
            {'column': fit.base.names[c], 'combines': text, 'value': float(v),
             'stderr': _number(s)}
            for c, text, v, s in zip(fit.base.independent, fit.base.describe(), fit.values,
                                     fit.stderr)]
        if fit.standard is not None:
            out['standard_parameters'] = {n: float(v) for n, v in
                                          zip(fit.base.names, fit.standard)}
    else:
        out['joints'] = identified.joints
    pathlib.Path(path).write_text(
        '# arm_kinematics identified model (arm-kinematics sysid fit --save); SI units\n'
        + yaml.safe_dump(out, sort_keys=False))


def load_model(path: str | pathlib.Path) -> IdentifiedModel:
    """Read a model file; ModelFileError naming the problem."""
    try:
        data = yaml.safe_load(pathlib.Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ModelFileError(f'cannot read the model file {path}: {error}') from error
    if not isinstance(data, dict) or data.get('format') != FORMAT:
        raise ModelFileError(f'{path} is not an identified model (no "format: {FORMAT}")')
    if data.get('version') != VERSION:
        raise ModelFileError(f'{path} is version {data.get("version")!r}; this arm_kinematics '
                             f'reads version {VERSION}')
    try:
        kind = data['model']
        names = tuple(str(n) for n in data['joint_names'])
        settings = {'window': float(data['filter']['window']),
                    'order': int(data['filter']['order']),
                    'gap_factor': float(data['filter']['gap_factor'])}
        if kind == 'per-joint':
            joints = {n: {k: _optional(data['joints'][n].get(k))
                          for k in PER_JOINT_KEYS + ('holding_torque',)} for n in names}
            return IdentifiedModel(kind, names, settings, joints=joints)
        if kind != 'rigid-body':
            raise ModelFileError(f'{path}: model {kind!r} is not one of {", ".join(MODELS)}')
        model = _build(data['kinematics'])
        return IdentifiedModel(kind, names, settings, model=model,
                               fit=_rigid_fit(path, model, names, settings, data))
    except (KeyError, TypeError, ValueError) as error:
        if isinstance(error, ModelFileError):
            raise
        raise ModelFileError(f'{path}: malformed model file ({type(error).__name__}: '
                             f'{error})') from error


def validation(predicted: np.ndarray, measured: np.ndarray,
               joint_names: tuple[str, ...]) -> dict:
    """
    Per joint the RMSE [N m] of predicted against measured torque and its ratio to the RMS.

    Over the samples with a prediction; {joint: {'rmse', 'rms', 'ratio', 'samples'}}.
    """
    out = {}
    for j, joint in enumerate(joint_names):
        rows = np.isfinite(predicted[:, j])
        error = float(np.sqrt(np.mean((predicted[rows, j] - measured[rows, j]) ** 2)))
        rms = float(np.sqrt(np.mean(measured[rows, j] ** 2)))
        out[joint] = {'rmse': error, 'rms': rms, 'ratio': error / rms if rms else None,
                      'samples': int(rows.sum())}
    return out


def _filter(settings: dict) -> dict:
    return {'window': float(settings['window']), 'order': int(settings['order']),
            'gap_factor': float(settings['gap_factor'])}


def _number(value: float) -> Optional[float]:
    return float(value) if math.isfinite(value) else None


def _optional(value) -> Optional[float]:
    return None if value is None else float(value)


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
    base = rb.base_parameters(rb.Regressor(model))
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
                           nan, nan, 0, dict(settings), (), standard)
