"""Results files: BOP CSV of poses (mm, row-major R) plus a JSON sidecar of run metadata."""

import csv
import json
import os
from pathlib import Path

import numpy as np

from binsim.errors import UsageError
from binsim.schema import invalid
from binsim.reader import plain
from binsim.units import MM, pose_to_bop

BOP_FIELDS = ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"]


def dataset_ids(data):
    """BOP ids of an open dataset's objects and scenes (:attr:`binsim.reader.Reader.obj_ids`, ``image_ids``).

    A BOP dataset has its own. A binsim dataset numbers its parts from 1 in
    sorted name order and scene ``i`` is image ``(scene_id i, im_id 0)``, the ids
    ``binsim export-bop`` gives it, so results match the exported dataset.

    Parameters
    ----------
    data : binsim.reader.Reader

    Returns
    -------
    obj_ids : dict
        Object name -> obj_id.
    image_ids : list of (int, int)
        ``(scene_id, im_id)`` of each scene index.
    """
    return dict(data.obj_ids), list(data.image_ids)


def atomic_write_text(path, text):
    """Write a text file under a temporary name, then rename it into place."""
    path = Path(path)
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_bop_csv(path, rows):
    """Write pose estimates as a BOP results CSV.

    Parameters
    ----------
    path : path
    rows : iterable of dict
        ``scene_id``, ``im_id``, ``obj_id`` int, ``score`` float, ``T`` (4, 4) float
        ``T_camera_object`` in metres, ``time`` float seconds (per scene, as BOP:
        the same value on every row of a scene).
    """
    lines = [",".join(BOP_FIELDS)]
    for r in rows:
        R, t = pose_to_bop(r["T"])
        R, t = " ".join(f"{v:.9g}" for v in R), " ".join(f"{v:.6f}" for v in t)
        lines.append(f"{r['scene_id']},{r['im_id']},{r['obj_id']},{r['score']:.9g},{R},{t},{r['time']:.6f}")
    atomic_write_text(path, "\n".join(lines) + "\n")


def read_bop_csv(path):
    """Read a BOP results CSV: :func:`iter_bop_csv` as a list."""
    return list(iter_bop_csv(path))


# Rows converted at a time: a block's text is what is held besides the rows made, not the file's
# (a million-row file held as text took 2 GB); large enough that numpy converts the poses.
_BLOCK_ROWS = 50_000


def iter_bop_csv(path):
    """The rows of a BOP results CSV, read and converted a block at a time.

    A row whose ids can be read but whose pose, score or time cannot (too few fields, not
    numbers) is kept with NaN in their place: scoring counts it as an invalid hypothesis of
    its scene (:func:`evaluate.score.valid_hypotheses`) instead of failing the file. Blank
    lines are skipped.

    Yields
    ------
    dict
        ``scene_id``, ``im_id``, ``obj_id`` int, ``score`` float, ``T`` (4, 4)
        float ``T_camera_object`` in metres, ``time`` float.

    Raises
    ------
    UsageError
        No such file, missing columns, or a row whose ``scene_id``, ``im_id`` or ``obj_id``
        is not an integer (it cannot be attributed to a scene); raised when the reading
        reaches it, rows before it having been yielded.
    """
    path = Path(path)
    if not path.exists():
        raise UsageError(f"results file not found: {path}")
    with path.open(newline="", errors="replace") as f:
        reader = csv.reader(f)
        header = next(reader, [])
        missing = set(BOP_FIELDS) - set(header)
        if missing:
            raise UsageError(f"{path}: not a BOP results CSV (missing columns {', '.join(sorted(missing))})")
        column = {name: i for i, name in enumerate(header)}  # a repeated name: its last column, as csv.DictReader
        block = []
        for fields in reader:
            if fields:
                block.append((reader.line_num, fields))
            if len(block) == _BLOCK_ROWS:
                yield from _block_rows(block, column, path)
                block = []
        yield from _block_rows(block, column, path)


def _block_rows(block, column, path):
    """The row dicts of ``[(line number, fields)]`` (see :func:`iter_bop_csv`); a missing field reads as None."""
    def field(fields, name):
        i = column[name]
        return fields[i] if i < len(fields) else None

    out = []
    for line, fields in block:
        ids = {}
        for key in ("scene_id", "im_id", "obj_id"):
            try:
                ids[key] = int(field(fields, key))
            except (TypeError, ValueError):
                raise invalid(key, field(fields, key), "an integer", what="results column",
                              where=f"{path}, line {line}") from None
        out.append({**ids, "score": _number(field(fields, "score")), "time": _number(field(fields, "time"))})
    poses = _poses([field(f, "R") for _, f in block], [field(f, "t") for _, f in block])
    for row, T in zip(out, poses):
        row["T"] = T
    return out


def _poses(R_texts, t_texts):
    """(n, 4, 4) poses [m] of BOP ``R`` and ``t`` fields (:func:`binsim.units.pose_from_bop`), NaN where unreadable.

    The numbers of all rows are converted at once (a Python call per row took most of the time of
    reading a million-row file); only if that fails are the rows converted one by one.
    """
    def numbers(texts, n):
        fields = [t.split() if isinstance(t, str) else [] for t in texts]  # None: the row ended before it
        ok = np.array([len(f) == n for f in fields], dtype=bool)
        values = np.full((len(fields), n), np.nan)
        try:
            values[ok] = np.array([f for f, good in zip(fields, ok) if good], dtype=np.float64).reshape(-1, n)
        except ValueError:  # a field that is not a number: find it row by row
            for i in np.flatnonzero(ok):
                try:
                    values[i] = np.array(fields[i], dtype=np.float64)
                except ValueError:
                    pass
        return values

    R, t = numbers(R_texts, 9), numbers(t_texts, 3)
    bad = np.isnan(R).any(axis=1) | np.isnan(t).any(axis=1)
    T = np.zeros((len(R), 4, 4))
    T[:, :3, :3] = R.reshape(-1, 3, 3)
    T[:, :3, 3] = t / MM
    T[:, 3, 3] = 1.0
    T[bad] = np.nan
    return T


def _number(text):
    try:
        return float(text)
    except (TypeError, ValueError):
        return float("nan")


def read_hypotheses(path, obj_ids, image_index=None, skip=()):
    """A BOP results CSV as hypotheses per scene.

    Parameters
    ----------
    path : path
    obj_ids : dict
        Object name -> BOP obj_id (a run's sidecar ``obj_ids``, or :func:`dataset_ids`).
    image_index : dict or None
        ``(scene_id, im_id)`` -> scene index (from :func:`dataset_ids`); None: a binsim
        dataset's ids, scene index = scene_id and im_id 0.
    skip : collection of (int, int)
        Images whose rows are passed over: those of a checked run that the dataset does not hold.

    Returns
    -------
    dict
        ``{scene index: [(object name, T_camera_object (4, 4) m, score), ...]}``.

    Raises
    ------
    UsageError
        An obj_id or an image that is not in the dataset.
    """
    names = {i: o for o, i in obj_ids.items()}
    by_scene = {}
    for row in iter_bop_csv(path):
        if row["obj_id"] not in names:
            raise UsageError(f"{path}: obj_id {row['obj_id']} is not one of the dataset's objects {obj_ids}")
        image = (row["scene_id"], row["im_id"])
        if image in skip:
            continue
        if image_index is None:
            index = image[0] if image[1] == 0 else None
        else:
            index = image_index.get(image)
        if index is None:
            raise UsageError(f"{path}: scene_id {image[0]}, im_id {image[1]} is not an image of the dataset")
        by_scene.setdefault(index, []).append((names[row["obj_id"]], row["T"], row["score"]))
    return by_scene


def write_json(path, data):
    """Write strict JSON (NaN and infinities become null) atomically."""
    atomic_write_text(path, json.dumps(_finite(data), indent=2, allow_nan=False) + "\n")


def _finite(x):
    if isinstance(x, dict):
        return {str(k): _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    x = plain(x)
    if isinstance(x, list):
        return _finite(x)
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x
