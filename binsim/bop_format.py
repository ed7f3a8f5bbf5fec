"""The BOP dataset layout binsim writes and reads (bop_toolkit's docs/bop_datasets_format.md, docs/bop.md).

The mapping: a binsim scene is a BOP scene folder holding one image, ``im_id``
0, and ``scene_id`` is the scene's index, as ``bench`` writes its results CSVs.
``obj_id`` numbers the parts from 1 in sorted name order
(:attr:`binsim.reader.Reader.obj_ids`). ``binsim_info.json`` in the root keeps
what BOP has no field for (part names, config, attributes), so that reading an
exported dataset restores them. Files hold millimetres, row-major matrices and
uint16 Z-depth PNGs; everything in memory is metres (:mod:`binsim.units`).
:mod:`binsim.bop_write` writes this layout, :mod:`binsim.bop_read` reads it.
"""

import re

INFO = "binsim_info.json"
# binsim's own model points per part (what it fits estimators on and scores with), beside the BOP files.
POINTS_DIR = "binsim_model_points"
TARGETS = "test_targets_bop19.json"
SCENE_FILES = ("scene_camera.json", "scene_gt.json", "scene_gt_info.json")
SPLIT = re.compile(r"(train|val|test)(_\w+)?")


def model_file(obj_id):
    """File name of a part's model PLY in a models folder."""
    return f"obj_{obj_id:06d}.ply"
