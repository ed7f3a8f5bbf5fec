"""Digests of a dataset's ground truth: what scores depend on, whatever the bytes of the file that holds it.

A results file names its dataset by these digests beside the file's SHA-256: a dataset
regenerated with the same seed and code has other bytes (a creation time, a path) but the
same digests, and one whose piles moved has other digests, which the file hash cannot tell
apart. Values are rounded before hashing (:data:`DECIMALS`) so that last-bit differences
between CPUs do not count as other piles; a micrometre or a microradian does.
"""

import hashlib
import json

import numpy as np

# Decimal places kept per quantity (metres, unitless rotation entries, pixels, fractions).
DECIMALS = {"translation": 6, "rotation": 6, "K": 4, "visib_fract": 4, "vertices": 7, "symmetries": 6}


def _hash(*parts):
    h = hashlib.sha256()
    for p in parts:
        h.update(p if isinstance(p, bytes) else json.dumps(p, sort_keys=True).encode())
    return h.hexdigest()


def _rounded(x, kind):
    """``x`` as float64 rounded to ``DECIMALS[kind]`` places, -0.0 made 0.0, as bytes."""
    a = np.round(np.asarray(x, dtype=np.float64), DECIMALS[kind]) + 0.0
    return np.ascontiguousarray(a).tobytes()


def objects_digest(objects):
    """Hex SHA-256 of the parts: names, mesh vertices and faces, symmetries, diameters.

    Parameters
    ----------
    objects : dict
        ``{name: binsim.reader.StoredObject}``, metres.
    """
    parts = []
    for name in sorted(objects):
        o = objects[name]
        syms = json.loads(json.dumps(o.symmetries or {}), parse_float=lambda s: round(float(s), DECIMALS["symmetries"]))
        parts += [name, _rounded(o.mesh_vertices, "vertices"),
                  np.ascontiguousarray(np.asarray(o.mesh_faces, dtype=np.int64)).tobytes(), syms,
                  round(float(o.diameter), DECIMALS["vertices"])]
    return _hash(*parts)


def frame_digest(gt):
    """Hex SHA-256 of one frame's ground truth (:meth:`binsim.reader.Reader.ground_truth`).

    Parameters
    ----------
    gt : dict
        ``gt_object`` (K,) str, ``gt_id`` (K,) int, ``gt_T_camera_object`` (K, 4, 4) float m,
        ``visib_fract`` (K,) float, ``K`` (3, 3) float px, ``image_size`` (width, height).
    """
    T = np.asarray(gt["gt_T_camera_object"], dtype=np.float64).reshape(-1, 4, 4)
    return _hash([str(o) for o in gt["gt_object"]], [int(i) for i in gt["gt_id"]],
                 _rounded(T[:, :3, :3], "rotation"), _rounded(T[:, :3, 3], "translation"),
                 _rounded(gt["visib_fract"], "visib_fract"), _rounded(gt["K"], "K"),
                 [int(s) for s in gt["image_size"]])


def ground_truth_digests(data, indices=None):
    """The digests a results sidecar records of the scenes it holds.

    Parameters
    ----------
    data : binsim.reader.Reader
    indices : iterable of int, optional
        Scene indices; default all.

    Returns
    -------
    dict
        ``objects``: :func:`objects_digest`; ``scenes``: ``{index: frame_digest}``.
    """
    indices = range(len(data)) if indices is None else indices
    return {"objects": objects_digest(data.objects),
            "scenes": {int(i): frame_digest(data.ground_truth(i)) for i in indices}}


def differences(recorded, found):
    """What differs between two :func:`ground_truth_digests`, as a short phrase, or None when equal.

    Only the scenes ``recorded`` holds are compared; a scene missing from ``found`` differs.
    """
    if recorded["objects"] != found["objects"]:
        return f"the parts differ (digest {recorded['objects'][:12]} against {found['objects'][:12]})"
    ours, theirs = ({str(k): v for k, v in d["scenes"].items()} for d in (recorded, found))
    bad = [i for i, d in ours.items() if theirs.get(i) != d]
    if not bad:
        return None
    return (f"{len(bad)} of {len(ours)} scenes differ, first scene {bad[0]} "
            f"(digest {ours[bad[0]][:12]} against {theirs.get(bad[0], 'none')[:12]})")


def combined(digests):
    """One hex SHA-256 for :func:`ground_truth_digests`: the parts and the scenes, in index order."""
    scenes = sorted((int(i), d) for i, d in digests["scenes"].items())
    return _hash(digests["objects"], scenes)
