"""Argument validation shared by the evaluation modules: every failure is a UsageError naming the argument.

A :class:`~binsim.errors.UsageError` is a ValueError that the CLIs turn into one line and
exit code 2: a results file with a bad pose stops ``bench score`` like any other bad input.
"""

import numpy as np

from binsim.errors import UsageError

# Loose enough for rotations parsed from 6-decimal text (BOP models_info, CSV results),
# tight enough to catch scaled, reflected or transposed-4x4 mistakes.
ROTATION_ATOL = 1e-4


def array(x, name, dtype=np.float64):
    """``x`` as an array of ``dtype``; a UsageError naming ``name`` if it is not numeric."""
    try:
        return np.asarray(x, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"{name} must be a numeric array; {exc}") from None


def finite(a, name):
    """Raise unless every entry of ``a`` is finite."""
    if not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        where = "" if a.ndim == 0 else f" at index {tuple(int(i) for i in bad)}"
        raise UsageError(f"{name} must be finite; got {a[tuple(bad)]!r}{where}")
    return a


def _rotation_defect(R):
    """Largest |R R^T - I| entry and det, for (..., 3, 3) ``R``."""
    gram = R @ np.swapaxes(R, -1, -2)
    return np.abs(gram - np.eye(3)).max(axis=(-2, -1)), np.linalg.det(R)


def rigid_ok(T):
    """Which of the (n, 4, 4) ``T`` are finite rigid motions (rotation block, last row 0 0 0 1): (n,) bool.

    The test :func:`rigid` applies, without raising: scoring uses it to set aside a bad hypothesis.
    """
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    ok = np.isfinite(T).all(axis=(1, 2))
    R = np.where(ok[:, None, None], T[:, :3, :3], np.eye(3))
    defect, det = _rotation_defect(R)
    last = np.abs(T[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1) <= ROTATION_ATOL
    return ok & (defect <= ROTATION_ATOL) & (np.abs(det - 1.0) <= ROTATION_ATOL) & last


def rotations(R, name, batch=False):
    """Validate one (3, 3) rotation or, with ``batch``, an (n, 3, 3) stack."""
    R = finite(array(R, name), name)
    want = "(n, 3, 3)" if batch else "(3, 3)"
    if R.shape[-2:] != (3, 3) or R.ndim != (3 if batch else 2):
        raise UsageError(f"{name} must have shape {want}; got {R.shape}")
    defect, det = _rotation_defect(R)
    bad = np.flatnonzero(np.atleast_1d((defect > ROTATION_ATOL) | (np.abs(det - 1.0) > ROTATION_ATOL)))
    if bad.size:
        i = int(bad[0])
        label = f"{name}[{i}]" if batch else name
        d, g = np.atleast_1d(det)[i], np.atleast_1d(defect)[i]
        raise UsageError(f"{label} must be a rotation matrix (orthonormal, det +1); "
                         f"got det={d:.6g}, max |R R^T - I| = {g:.3g}")
    return R


def translations(t, name, batch=False):
    """Validate a (3,) or (3, 1) translation, or with ``batch`` an (n, 3) or (n, 3, 1) stack; return (3,) / (n, 3)."""
    t = finite(array(t, name), name)
    if batch:
        if t.ndim == 3 and t.shape[1:] == (3, 1):
            t = t[:, :, 0]
        if t.ndim != 2 or t.shape[1] != 3:
            raise UsageError(f"{name} must have shape (n, 3) or (n, 3, 1); got {t.shape}")
        return t
    if t.shape not in ((3,), (3, 1)):
        raise UsageError(f"{name} must have shape (3,) or (3, 1); got {t.shape}")
    return t.reshape(3)


def poses(R, t, name):
    """Validate an (n, 3, 3) stack ``R_<name>`` and a matching (n, 3) stack ``t_<name>``."""
    R = rotations(R, f"R_{name}", batch=True)
    t = translations(t, f"t_{name}", batch=True)
    if len(R) != len(t):
        raise UsageError(f"R_{name} and t_{name} must have the same length; got {len(R)} and {len(t)}")
    return R, t


def points(pts, name="pts"):
    """Validate an (n, 3) point set with n >= 1."""
    pts = finite(array(pts, name), name)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise UsageError(f"{name} must have shape (n, 3) with n >= 1; got {pts.shape}")
    return pts


def intrinsics(K, name="K"):
    """Validate a (3, 3) camera matrix."""
    K = finite(array(K, name), name)
    if K.shape != (3, 3):
        raise UsageError(f"{name} must have shape (3, 3); got {K.shape}")
    return K


def rigid(T, name):
    """Validate a (4, 4) rigid motion: rotation block, last row 0 0 0 1."""
    T = finite(array(T, name), name)
    if T.shape != (4, 4):
        raise UsageError(f"{name} must be a 4x4 matrix (16 numbers, row-major); got shape {T.shape}")
    rotations(T[:3, :3], f"{name} rotation block")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_ATOL):
        raise UsageError(f"{name} must have last row 0 0 0 1; got {T[3].tolist()}")
    return T


def symmetries(syms, name="syms"):
    """Validate symmetry transforms: an (S, 4, 4) array or a BOP list of {'R', 't'} dicts; return (S, 4, 4)."""
    if isinstance(syms, (list, tuple)) and syms and isinstance(syms[0], dict):
        stack = []
        for i, s in enumerate(syms):
            if not isinstance(s, dict) or set(s) != {"R", "t"}:
                raise UsageError(f"{name}[{i}] must be a dict with keys 'R' and 't'")
            T = np.eye(4)
            T[:3, :3] = rotations(s["R"], f"{name}[{i}]['R']")
            T[:3, 3] = translations(s["t"], f"{name}[{i}]['t']")
            stack.append(T)
        return np.stack(stack)
    S = finite(array(syms, name), name)
    if S.ndim != 3 or S.shape[1:] != (4, 4) or len(S) == 0:
        raise UsageError(f"{name} must have shape (S, 4, 4) with S >= 1 (see symmetry_transforms); got {S.shape}")
    rotations(S[:, :3, :3], f"{name} rotation blocks", batch=True)
    if not np.allclose(S[:, 3], [0.0, 0.0, 0.0, 1.0], atol=ROTATION_ATOL):
        raise UsageError(f"{name} must have last rows 0 0 0 1")
    return S


def positive(x, name):
    """Validate a finite scalar > 0; return it as float."""
    x = finite(array(x, name), name)
    if x.ndim != 0 or not x > 0:
        raise UsageError(f"{name} must be a positive scalar; got {x!r}")
    return float(x)


def vector(x, name, n):
    """Validate a finite (n,) vector."""
    x = finite(array(x, name), name)
    if x.shape != (n,):
        raise UsageError(f"{name} must have shape ({n},); got {x.shape}")
    return x
