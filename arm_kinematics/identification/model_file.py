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

import pathlib

from arm_kinematics.identification.model_kind import (
    filter_settings, IdentifiedModel, ModelFileError)
from arm_kinematics.identification.models import kind_of, MODELS
from arm_kinematics.identification.per_joint_model import PER_JOINT_KEYS
import numpy as np
import yaml

__all__ = ['FORMAT', 'from_fit', 'IdentifiedModel', 'load_model', 'ModelFileError', 'MODELS',
           'PER_JOINT_KEYS', 'save_model', 'validation', 'VERSION']

FORMAT = 'arm_kinematics/identified_model'
VERSION = 1


def from_fit(result, model=None) -> IdentifiedModel:
    """Return the IdentifiedModel of a fit (a RigidBodyFit with its model, or a FitResult)."""
    return kind_of(result).identified(result, model)


def save_model(path: str | pathlib.Path, identified: IdentifiedModel) -> None:
    """Write the model file (module docstring)."""
    out = {'format': FORMAT, 'version': VERSION, 'model': identified.kind,
           'joint_names': list(identified.joint_names), 'filter': dict(identified.settings),
           **MODELS.get(identified.kind).to_file(identified)}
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
        settings = filter_settings(data['filter'])
        if kind not in MODELS:
            raise ModelFileError(f'{path}: model {kind!r} is not one of '
                                 f'{", ".join(MODELS.names)}')
        return MODELS.get(kind).from_file(path, data, names, settings)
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
