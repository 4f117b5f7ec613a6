"""
Transmissions: how actuators drive joints, from a YAML file or a URDF's ros2_control (no ROS).

An arm's actuators (motors) reach its joints through gears, belts and linkages. For the
identification the map that matters is the position map R (actuators x joints):
actuator angle = R (joint angle - offset). Actuator velocities are R qd, and joint torques are
R^T times the actuator torques (power is kept), so an actuator's rotor inertia I_a, viscous
friction F_v and Coulomb friction F_s, each acting on the actuator's own velocity, add

    R^T (I_a R qdd + F_v R qd + F_s sign(R qd))

to the joint torques. A diagonal R = diag(n) gives the classic reflected terms n^2 I_a, n^2 F_v,
|n| F_s on each joint.

Two sources, both giving :class:`Transmission`:

* YAML (:func:`load_yaml`)::

      joints: [joint_5, joint_6]
      actuators: [motor_5, motor_6]
      reduction:              # actuator angle = sum over joints of reduction[a][j] * joint angle
        - [45, 0]
        - [32, 32]
      offsets: [0.0, 0.0]     # optional, joint side [rad]

* a URDF's ``<ros2_control>`` ``<transmission>`` elements (:func:`from_urdf`): a ``<plugin>``,
  its ``<actuator>`` and ``<joint>`` children (``role`` actuator1/joint1..., else document
  order) with ``<mechanical_reduction>`` (default 1) and, for joints, ``<offset>`` (default 0).
  R is ros2_control transmission_interface's joint-to-actuator position map:

  - ``SimpleTransmission``: R = [[n]] (n the joint's reduction);
  - ``DifferentialTransmission``: R = [[na1 nj1, na1 nj2], [na2 nj1, -na2 nj2]];
  - ``FourBarLinkageTransmission``: R = [[nj1 na1, 0], [na2, na2 nj2]].

:func:`load` reads and merges both (the file wins where both describe a joint);
:func:`complete` gives the whole arm's R in the arm's joint order: joints no transmission
names get a 1:1 drive of their own. Bad input raises :class:`TransmissionError` naming the
problem: an unknown plugin, a joint that is not the arm's or named twice, a reduction of the
wrong shape, a singular reduction.
"""

from __future__ import annotations

import dataclasses
import pathlib
import re
from typing import Optional, Sequence
import xml.etree.ElementTree as ET

import numpy as np
import yaml

SINGULAR_TOLERANCE = 1e-9     # |det R| / prod of its rows' norms below this: singular
PLUGINS = ('SimpleTransmission', 'DifferentialTransmission', 'FourBarLinkageTransmission')
DEFAULT_ACTUATOR = '{joint}_actuator'   # the actuator of a joint no transmission names


class TransmissionError(ValueError):
    """A transmission description that cannot be used; the message names the problem."""


@dataclasses.dataclass(frozen=True)
class Transmission:
    """
    Actuators driving joints: actuator angle = reduction (joint angle - offsets).

    joints (J,), actuators (A,) names; reduction (A, J); offsets (J,) [rad], joint side.
    """

    joints: tuple[str, ...]
    actuators: tuple[str, ...]
    reduction: np.ndarray
    offsets: np.ndarray

    def __post_init__(self) -> None:
        joints, actuators = tuple(self.joints), tuple(self.actuators)
        for kind, names in (('joint', joints), ('actuator', actuators)):
            if not all(isinstance(n, str) and n for n in names):
                raise TransmissionError(f'{kind} names must be non-empty strings: {names!r}')
            twice = sorted({n for n in names if names.count(n) > 1})
            if twice:
                raise TransmissionError(f'{kind} {twice[0]!r} is named twice')
        try:
            reduction = np.array(self.reduction, dtype=float)
            offsets = np.array(self.offsets, dtype=float).reshape(-1)
        except (TypeError, ValueError) as error:
            raise TransmissionError(f'the reduction and offsets must be numbers: {error}') \
                from None
        if reduction.shape != (len(actuators), len(joints)):
            raise TransmissionError(
                f'the reduction must have one row per actuator ({len(actuators)}) and one '
                f'column per joint ({len(joints)}), got shape {reduction.shape}')
        if offsets.shape != (len(joints),):
            raise TransmissionError(f'offsets must have one value per joint ({len(joints)}), '
                                    f'got {offsets.shape[0]}')
        if not (np.isfinite(reduction).all() and np.isfinite(offsets).all()):
            raise TransmissionError('the reduction and offsets must be finite numbers')
        if len(actuators) != len(joints):
            raise TransmissionError(f'{len(actuators)} actuators for {len(joints)} joints: the '
                                    'reduction must be square (one actuator per joint)')
        norms = np.prod(np.linalg.norm(reduction, axis=1)) if len(joints) else 1.0
        if len(joints) and (norms == 0.0 or abs(np.linalg.det(reduction)) / norms
                            < SINGULAR_TOLERANCE):
            raise TransmissionError(f'the reduction of joints {", ".join(joints)} is singular: '
                                    'the joints cannot be told from the actuators')
        object.__setattr__(self, 'joints', joints)
        object.__setattr__(self, 'actuators', actuators)
        object.__setattr__(self, 'reduction', reduction)
        object.__setattr__(self, 'offsets', offsets)

    @property
    def diagonal(self) -> bool:
        """Whether each actuator drives one joint only (R diagonal)."""
        return bool(np.all(self.reduction == np.diag(np.diag(self.reduction))))

    def to_dict(self) -> dict:
        """Return the YAML form (plain lists)."""
        return {'joints': list(self.joints), 'actuators': list(self.actuators),
                'reduction': [[float(v) for v in row] for row in self.reduction],
                'offsets': [float(v) for v in self.offsets]}


def from_dict(data, source: str = 'the transmission') -> Transmission:
    """Return the Transmission of a YAML mapping (module docstring); TransmissionError."""
    if not isinstance(data, dict):
        raise TransmissionError(f'{source}: not a mapping with joints, actuators, reduction')
    unknown = sorted(set(data) - {'joints', 'actuators', 'reduction', 'offsets'})
    if unknown:
        raise TransmissionError(f'{source}: unknown key(s) {", ".join(unknown)}')
    missing = [k for k in ('joints', 'actuators', 'reduction') if k not in data]
    if missing:
        raise TransmissionError(f'{source}: missing {", ".join(missing)}')
    joints, actuators = data['joints'], data['actuators']
    if not isinstance(joints, list) or not isinstance(actuators, list):
        raise TransmissionError(f'{source}: joints and actuators must be lists of names')
    reduction = data['reduction']
    if not isinstance(reduction, list) or not all(isinstance(r, list) for r in reduction):
        raise TransmissionError(f'{source}: reduction must be a list of rows (one per actuator)')
    if any(len(row) != len(joints) for row in reduction):
        raise TransmissionError(f'{source}: each reduction row must have one value per joint '
                                f'({len(joints)})')
    offsets = data.get('offsets', [0.0] * len(joints))
    try:
        return Transmission(tuple(str(j) for j in joints), tuple(str(a) for a in actuators),
                            reduction, offsets)
    except TransmissionError as error:
        raise TransmissionError(f'{source}: {error}') from None


def load_yaml(path: str | pathlib.Path) -> Transmission:
    """Read a transmission YAML file (module docstring); TransmissionError naming the file."""
    try:
        data = yaml.safe_load(pathlib.Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise TransmissionError(f'cannot read the transmission {path}: {error}') from None
    return from_dict(data, str(path))


def _number(element: Optional[ET.Element], default: float, what: str) -> float:
    if element is None or element.text is None or not element.text.strip():
        return default
    try:
        return float(element.text)
    except ValueError:
        raise TransmissionError(f'{what} is not a number: {element.text.strip()!r}') from None


def _ordered(elements: list, prefix: str) -> list:
    """Elements by their role (prefix1, prefix2, ...), else in document order."""
    roles = [e.get('role', '') for e in elements]
    if all(re.fullmatch(rf'{prefix}\d+', r) for r in roles):
        return [e for _, e in sorted(zip((int(r[len(prefix):]) for r in roles), elements),
                                     key=lambda pair: pair[0])]
    return elements


def _plugin_map(plugin: str, name: str, na: list, nj: list) -> np.ndarray:
    kind = plugin.rsplit('/', 1)[-1].rsplit('::', 1)[-1]
    sizes = {'SimpleTransmission': 1, 'DifferentialTransmission': 2,
             'FourBarLinkageTransmission': 2}
    if kind not in sizes:
        raise TransmissionError(f'transmission {name!r}: plugin {plugin!r} is not one of '
                                f'{", ".join(PLUGINS)}')
    if len(nj) != sizes[kind] or len(na) != sizes[kind]:
        raise TransmissionError(f'transmission {name!r}: {kind} takes {sizes[kind]} joint(s) '
                                f'and actuator(s), got {len(nj)} and {len(na)}')
    if kind == 'SimpleTransmission':
        return np.array([[nj[0]]])
    if kind == 'DifferentialTransmission':
        return np.array([[na[0] * nj[0], na[0] * nj[1]], [na[1] * nj[0], -na[1] * nj[1]]])
    return np.array([[nj[0] * na[0], 0.0], [na[1], na[1] * nj[1]]])


def from_urdf(text: str, source: str = 'the URDF') -> Optional[Transmission]:
    """
    Return the Transmission of a URDF's ``<ros2_control>`` transmissions, None if it has none.

    ``text`` is the URDF's XML. TransmissionError naming the transmission when one is bad.
    """
    try:
        root = ET.fromstring(text)
    except ET.ParseError as error:
        raise TransmissionError(f'{source}: not XML: {error}') from None
    joints, actuators, blocks, offsets = [], [], [], []
    for control in root.iter('ros2_control'):
        for element in control.iter('transmission'):
            name = element.get('name', '?')
            plugin = element.findtext('plugin', '').strip()
            joint_elements = _ordered(element.findall('joint'), 'joint')
            actuator_elements = _ordered(element.findall('actuator'), 'actuator')
            nj = [_number(j.find('mechanical_reduction'), 1.0,
                          f'transmission {name!r}: joint {j.get("name")!r} reduction')
                  for j in joint_elements]
            na = [_number(a.find('mechanical_reduction'), 1.0,
                          f'transmission {name!r}: actuator {a.get("name")!r} reduction')
                  for a in actuator_elements]
            blocks.append(_plugin_map(plugin, name, na, nj))
            joints += [str(j.get('name', '')) for j in joint_elements]
            actuators += [str(a.get('name', '')) for a in actuator_elements]
            offsets += [_number(j.find('offset'), 0.0,
                                f'transmission {name!r}: joint {j.get("name")!r} offset')
                        for j in joint_elements]
    if not blocks:
        return None
    reduction = np.zeros((len(actuators), len(joints)))
    row = column = 0
    for block in blocks:
        a, j = block.shape
        reduction[row:row + a, column:column + j] = block
        row, column = row + a, column + j
    try:
        return Transmission(tuple(joints), tuple(actuators), reduction, offsets)
    except TransmissionError as error:
        raise TransmissionError(f'{source}: {error}') from None


def merge(primary: Optional[Transmission], secondary: Optional[Transmission],
          warnings: Optional[list] = None) -> Optional[Transmission]:
    """
    Combine two descriptions; where both name a joint, ``primary``'s (the YAML) wins.

    The secondary's transmissions that share a joint with the primary are dropped whole (their
    actuators too), with a warning appended to ``warnings``.
    """
    if primary is None or secondary is None:
        return primary or secondary
    shared = [j for j in secondary.joints if j in primary.joints]
    if not shared:
        keep_rows = np.arange(len(secondary.actuators))
        keep_columns = np.arange(len(secondary.joints))
    else:
        if warnings is not None:
            warnings.append(f'the transmission file and the URDF both describe '
                            f'{", ".join(shared)}: the file wins')
        drop = np.isin(np.array(secondary.joints), shared)
        # every block touching a shared joint goes: rows driving it, columns those rows drive
        rows = np.flatnonzero(np.any(secondary.reduction[:, drop] != 0, axis=1))
        columns = np.flatnonzero(np.any(secondary.reduction[rows] != 0, axis=0) | drop)
        keep_rows = np.setdiff1d(np.arange(len(secondary.actuators)), rows)
        keep_columns = np.setdiff1d(np.arange(len(secondary.joints)), columns)
    joints = primary.joints + tuple(secondary.joints[c] for c in keep_columns)
    actuators = primary.actuators + tuple(secondary.actuators[r] for r in keep_rows)
    reduction = np.zeros((len(actuators), len(joints)))
    p = len(primary.joints)
    reduction[:len(primary.actuators), :p] = primary.reduction
    reduction[len(primary.actuators):, p:] = secondary.reduction[np.ix_(keep_rows, keep_columns)]
    offsets = np.concatenate((primary.offsets, secondary.offsets[keep_columns]))
    return Transmission(joints, actuators, reduction, offsets)


def load(path: Optional[str | pathlib.Path] = None, urdf: Optional[str | pathlib.Path] = None,
         warnings: Optional[list] = None) -> Optional[Transmission]:
    """
    Return the transmission of a YAML file and a URDF's ros2_control ones, None if neither has.

    Where both describe a joint the file wins, with a warning appended to ``warnings``
    (:func:`merge`): ``sysid fit``'s --transmission and --urdf, sysid_node's transmission_path
    and urdf_path. TransmissionError naming the file that cannot be read or used.
    """
    described = load_yaml(path) if path else None
    if urdf:
        try:
            text = pathlib.Path(urdf).read_text()
        except (OSError, UnicodeDecodeError) as error:
            raise TransmissionError(f'cannot read the URDF {urdf}: {error}') from None
        described = merge(described, from_urdf(text, str(urdf)), warnings)
    return described


def complete(transmission: Optional[Transmission], joint_names: Sequence[str]) -> Transmission:
    """
    Return the whole arm's transmission, columns in ``joint_names`` order.

    Joints the transmission does not name get a 1:1 drive (actuator ``<joint>_actuator``).
    TransmissionError when it names a joint that is not the arm's.
    """
    joint_names = tuple(joint_names)
    if transmission is None:
        return identity(joint_names)
    unknown = [j for j in transmission.joints if j not in joint_names]
    if unknown:
        raise TransmissionError(f'the transmission names joint(s) {", ".join(unknown)} that '
                                f'the arm does not have (it has {", ".join(joint_names)})')
    others = [j for j in joint_names if j not in transmission.joints]
    actuators = transmission.actuators + tuple(DEFAULT_ACTUATOR.format(joint=j) for j in others)
    clash = sorted(set(transmission.actuators) & set(actuators[len(transmission.actuators):]))
    if clash:
        raise TransmissionError(f'actuator {clash[0]!r} is named for a joint it does not drive')
    reduction = np.zeros((len(joint_names), len(joint_names)))
    offsets = np.zeros(len(joint_names))
    columns = [joint_names.index(j) for j in transmission.joints]
    a = len(transmission.actuators)
    reduction[:a, columns] = transmission.reduction
    offsets[columns] = transmission.offsets
    for k, joint in enumerate(others):
        reduction[a + k, joint_names.index(joint)] = 1.0
    return Transmission(joint_names, actuators, reduction, offsets)


def identity(joint_names: Sequence[str]) -> Transmission:
    """Return 1:1 drives of every joint (actuator ``<joint>_actuator``)."""
    joint_names = tuple(joint_names)
    return Transmission(joint_names, tuple(DEFAULT_ACTUATOR.format(joint=j) for j in joint_names),
                        np.eye(len(joint_names)), np.zeros(len(joint_names)))
