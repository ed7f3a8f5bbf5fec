"""The dataset a bench job works on, read once: path, name, split, ids, file hash and ground-truth digests."""

import dataclasses
from pathlib import Path

from binsim import dataset as ds_mod
from binsim.bop_read import BopDataset, locate
from binsim.bop_write import bop_name
from binsim.gt_digest import combined, differences, ground_truth_digests

from .. import results


@dataclasses.dataclass(frozen=True)
class DatasetRef:
    """A dataset as the bench names it; made by :meth:`open` and passed down.

    Attributes
    ----------
    path : Path
        The .h5 file or BOP directory given.
    name : str
        The .h5 file's stem, or the BOP dataset's root folder name.
    split : str
        The BOP split (``test`` for a .h5 file).
    sha256 : str
        :meth:`binsim.reader.Reader.sha256`: the bytes read.
    obj_ids : dict
        ``{name: obj_id}``.
    image_ids : list of (int, int)
        ``(scene_id, im_id)`` of each scene index.
    objects : dict
        ``{name: StoredObject}``.
    digests : dict
        :func:`binsim.gt_digest.ground_truth_digests` of every scene: what results are checked against.
    """

    path: Path
    name: str
    split: str
    sha256: str
    obj_ids: dict
    image_ids: list
    objects: dict
    digests: dict

    @classmethod
    def open(cls, path):
        """Read a dataset's identity (:func:`binsim.dataset.open`)."""
        with ds_mod.open(path) as data:
            ids, images = results.dataset_ids(data)
            # A BOP reader knows its root and split; a .h5 file is one split named test.
            name, split = (data.root.name, data.split) if isinstance(data, BopDataset) else (Path(path).stem, "test")
            digests = ground_truth_digests(data)  # reads every scene first: a damaged one is named as such
            return cls(Path(path), name, split.replace("_", "-"), data.sha256(), ids, images, dict(data.objects),
                       digests)

    def __len__(self):
        return len(self.image_ids)

    def csv_name(self, variant):
        """The results file name of ``variant`` on this dataset (:func:`csv_name`)."""
        return csv_name(variant, self.name, self.split)

    def digests_of(self, indices):
        """The ground-truth digests of some scenes, as a results sidecar records them."""
        return {"objects": self.digests["objects"], "scenes": {int(i): self.digests["scenes"][int(i)]
                                                               for i in indices}}

    def digest(self, indices):
        """One hex digest of the parts and some scenes' ground truth (:func:`binsim.gt_digest.combined`)."""
        return combined(self.digests_of(indices))

    def mismatch(self, recorded):
        """Why results recorded with ``recorded`` digests were not made on this ground truth, or None."""
        return differences(recorded, self.digests)


def csv_name(variant, name, split="test"):
    """BOP's results file name, ``METHOD_DATASET-SPLIT.csv``, as bop_toolkit parses it back.

    DATASET is the dataset's ``name`` without ``_`` and ``-`` (:func:`binsim.bop_write.bop_name`),
    the name ``binsim export-bop`` registers an export under; METHOD holds no underscore.
    """
    return f"{variant.replace('+', '-').replace('_', '-')}_{bop_name(name)}-{split}.csv"


def dataset_name(path):
    """A dataset's name in file names, without reading it: the .h5 file's stem, or a BOP dataset's root folder name."""
    return locate(path)[0].name if Path(path).is_dir() else Path(path).stem


def dataset_sha256(path):
    """SHA-256 of a dataset: the .h5 file's bytes, or what a BOP directory's reader reads (paths and bytes)."""
    with ds_mod.open(path) as data:
        return data.sha256()
