"""Units and digests at the seams: metres in memory, millimetres and row-major rotations in BOP files.

Everything binsim holds in memory is metres; millimetres exist only where a
convention asks for them (BOP files, results CSVs, scores), and they are
converted here or with :data:`MM`.
"""

import hashlib

import numpy as np

MM = 1000.0  # millimetres per metre


def pose_to_bop(T):
    """A pose as BOP writes it.

    Parameters
    ----------
    T : (4, 4) float
        Pose in metres.

    Returns
    -------
    R : list of 9 float
        Rotation, row-major.
    t : list of 3 float
        Translation in mm.
    """
    T = np.asarray(T, dtype=np.float64)
    return T[:3, :3].ravel().tolist(), (T[:3, 3] * MM).tolist()


def pose_from_bop(R, t):
    """The pose of a BOP rotation and translation.

    Parameters
    ----------
    R : (9,) or (3, 3) float, or numbers as str
        Rotation, row-major.
    t : (3,) float, or numbers as str
        Translation in mm.

    Returns
    -------
    (4, 4) float64
        Pose in metres.

    Raises
    ------
    ValueError
        ``R`` is not 9 numbers or ``t`` not 3.
    """
    T = np.eye(4)
    T[:3, :3] = np.reshape(np.asarray(R, dtype=np.float64), (3, 3))
    T[:3, 3] = np.reshape(np.asarray(t, dtype=np.float64), 3) / MM
    return T


def file_sha256(path, chunk=1 << 22):
    """Hex SHA-256 of a file's bytes, read in chunks (dataset files are gigabytes)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()
