"""
The Staubli TX40 cut the package ships (test/data/): how it was made from FIGAROH's data.

``python bench/tx40_data.py DATASET_DIR`` reads FIGAROH's ``pos_read_data.csv`` (motor encoder
angles [rad]) and ``curr_data.csv`` (motor torques [N m]), 5 kHz, and writes the joint-side log
``test/data/staubli_tx40.csv`` of 0 to CUT_SECONDS s, every DECIMATION-th sample (no filter:
the noise stays as measured), as the dataset's README says:

    q = R^-1 q_motor, then q2 -= pi/2 and q3 += pi/2 (the URDF's zero);  tau = R^T tau_motor

with R = diag(N), N = [32, 32, 45, -48, 45, 32] and R[5][4] = N6 (motor 6 turns with joints 5
and 6). The transmission is test/data/staubli_tx40_transmission.yaml (the same R), the
kinematics test/data/tx40_mdh_modified.urdf. Data: FIGAROH's examples (thanhndv212/figaroh-
examples, examples/staubli_TX40/), Apache License 2.0, copyright Thanh Nguyen and CNRS; see
test/data/NOTICE.
"""

from __future__ import annotations

import pathlib
import sys

import numpy as np

RATE = 5000.0                 # [Hz] of the measurement
DECIMATION = 2                # the cut keeps every 2nd sample: 2.5 kHz
CUT_SECONDS = 7.5             # [s] fit 0-5.5 s, predict 5.5-7.5 s
REDUCTION = np.array([32.0, 32.0, 45.0, -48.0, 45.0, 32.0])
JOINTS = tuple(f'joint_{k}' for k in range(1, 7))
DATA = pathlib.Path(__file__).resolve().parent.parent / 'test' / 'data'
CUT = DATA / 'staubli_tx40.csv'


def reduction() -> np.ndarray:
    """Return R (6, 6): motor angle = R joint angle."""
    out = np.diag(REDUCTION)
    out[5, 4] = REDUCTION[5]
    return out


def joint_side(q_motor: np.ndarray, tau_motor: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return joint angles [rad] and torques [N m] (N, 6) of motor angles and torques."""
    r = reduction()
    q = np.linalg.solve(r, q_motor.T).T
    q[:, 1] -= np.pi / 2
    q[:, 2] += np.pi / 2
    return q, tau_motor @ r


def main(dataset: str) -> None:
    """Write the cut (module docstring)."""
    folder = pathlib.Path(dataset)
    q_motor = np.loadtxt(folder / 'pos_read_data.csv', delimiter=',', skiprows=1)
    tau_motor = np.loadtxt(folder / 'curr_data.csv', delimiter=',', skiprows=1)
    q, tau = joint_side(q_motor, tau_motor)
    times = np.arange(len(q)) / RATE
    keep = np.flatnonzero(times < CUT_SECONDS)[::DECIMATION]
    columns = [times[keep, None]]
    for j in range(len(JOINTS)):
        columns += [q[keep, j:j + 1], tau[keep, j:j + 1]]
    header = 'time,' + ','.join(f'{j}_position,{j}_effort' for j in JOINTS)
    np.savetxt(CUT, np.hstack(columns), fmt='%.10g', delimiter=',', header=header,
               comments='')
    print(f'{len(keep)} samples written to {CUT}')


if __name__ == '__main__':
    main(sys.argv[1])
