"""What a pose overlay shows: masks of the correct, wrong and missed poses of one scene, cast by binsim's camera."""

import numpy as np
import trimesh

from binsim.camera import first_hits
from binsim.pinhole import Camera

from .operating_point import OperatingPoint
from .score import object_tables, scene_records, valid_hypotheses


def overlay_masks(scene, hypotheses, objects, op=OperatingPoint()):
    """Image masks of the correct and wrong estimates and of the missed instances of one scene.

    Correct: a hypothesis Hungarian-assigned (:func:`evaluate.score.scene_records`)
    to an instance within the operating point ``op``. Duplicates: other
    hypotheses among each part's N best-scored ones (N its instances in the
    scene, what a picker would take) that are within the thresholds of an
    instance already found; counted, not drawn (they lie on a green model).
    Wrong: the rest of those N. Missed: counted instances (visib_fract >=
    ``op.min_visib``) without a correct pose, from the ground-truth ``instance`` image.

    Parameters
    ----------
    scene : binsim.dataset.Scene
    hypotheses : list of (str, (4, 4) float, float)
        ``(object, T_camera_object [m], score)``.
    objects : dict
        ``{name: StoredObject}`` of the dataset.
    op : OperatingPoint

    Returns
    -------
    dict
        ``correct``, ``wrong``, ``missed``: lists of (H, W) bool, one per model or
        instance; ``duplicates``: int.
    """
    gt_object = np.array(scene.gt_object)
    picked = {True: [], False: []}  # hypothesis indices, by correctness
    missed, duplicates = [], 0
    valid = valid_hypotheses(hypotheses)
    for rec in scene_records(scene, hypotheses, object_tables(objects, op)):
        name = rec["object"]
        est = [i for i, hyp in enumerate(hypotheses) if hyp[0] == name and valid[i]]  # scene_records' order
        gt = np.flatnonzero(gt_object == name)
        ok = (rec["inst_hyp"] >= 0) & (rec["inst_te"] < op.tau_trans) & (rec["inst_re"] < op.tau_rot)
        correct = set(rec["inst_hyp"][ok].tolist())
        picked[True] += [est[h] for h in sorted(correct)]
        found = set(np.flatnonzero(ok).tolist())
        for h in np.argsort(-rec["scores"], kind="stable")[:len(gt)]:
            if h in correct:
                continue
            if (rec["hyp_cheapest"][h] in found and rec["hyp_te"][h] < op.tau_trans
                    and rec["hyp_re"][h] < op.tau_rot):
                duplicates += 1
            else:
                picked[False].append(est[h])
        missed += [scene.instance == gt[k] for k in np.flatnonzero(~ok & (rec["visib_fract"] >= op.min_visib))]
    h, w = scene.depth.shape
    camera = Camera(np.asarray(scene.K, dtype=np.float64), w, h, np.eye(4))
    meshes = {name: trimesh.Trimesh(o.mesh_vertices, o.mesh_faces, process=False) for name, o in objects.items()}
    masks = {}
    # Correct and wrong models are cast apart: a wrong duplicate of a correct pose would
    # otherwise z-fight with it and hide it.
    for key, correct in (("correct", True), ("wrong", False)):
        idx = picked[correct]
        labels = first_hits(camera, [meshes[hypotheses[i][0]] for i in idx],
                            np.array([hypotheses[i][1] for i in idx]).reshape(-1, 4, 4))
        masks[key] = [labels == j for j in range(len(idx))]
    return {**masks, "missed": missed, "duplicates": duplicates}
