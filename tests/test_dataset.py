"""Dataset format 2: the point cloud is derived from depth on read, bit for bit what format 1 stored."""

import json
import os
import subprocess
import sys
from dataclasses import replace

import h5py
import numpy as np
import pytest

from binsim import dataset
from binsim.errors import UsageError
from binsim.generate import generate, make_scene, make_setup
from binsim.objects import load_object
from conftest import tiny_config


def _v1_cloud(depth, K):
    """The cloud as format 1 stored it: binsim 0.1's ``sensors.backproject``, written out independently."""
    h, w = depth.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays = np.zeros((h, w, 6), dtype=np.float32)
    rays[..., 3] = (u - K[0, 2]) / K[0, 0]
    rays[..., 4] = (v - K[1, 2]) / K[1, 1]
    rays[..., 5] = 1.0
    pixel = np.flatnonzero(depth.ravel() > 0).astype(np.int32)
    points = rays[..., 3:].reshape(-1, 3)[pixel]
    points *= depth.ravel()[pixel, None]
    return points, pixel


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """A two-scene format-2 dataset (one scene with Kinect v1 dropouts) and its setup."""
    out = tmp_path_factory.mktemp("ds") / "d.h5"
    setup = make_setup(tiny_config("sensor=kinect-v1", count=(3, 3)), [load_object("conrod", n_points=64)])
    generate(setup, out, 2)
    return out, setup


def _to_version_1(src, dst):
    """Rewrite a single-frame dataset in the format-1 layout: flat scene groups, cloud stored (gzip, as then),
    no depth_clean, rgb or gt_id."""
    with h5py.File(src, "r") as a, h5py.File(dst, "w") as b, dataset.open(src) as data:
        b.attrs.update(a.attrs)
        b.attrs["format_version"] = 1
        a.copy(a["objects"], b, "objects")
        for scene in data:
            out = b.create_group(f"scenes/{scene.index:06d}")
            out.attrs.update({k: v for k, v in scene.attrs.items() if k != "layout"})
            for key in ("depth", "instance", "K", "T_world_camera", "gt_T_camera_object", "gt_T_world_object",
                        "visib_fract", "px_visib", "px_all"):
                out.create_dataset(key, data=getattr(scene, key), compression="gzip", compression_opts=1, shuffle=True)
            out.create_dataset("gt_object", data=np.array(scene.gt_object, dtype=h5py.string_dtype()))
            points, pixel = _v1_cloud(scene.depth, scene.K)
            out.create_dataset("points", data=points[::2], compression="gzip", shuffle=True)  # stored: read as is
            out.create_dataset("pixel", data=pixel[::2], compression="gzip", shuffle=True)


def test_cloud_on_read_is_bit_identical_to_what_version_1_stored(made):
    out, setup = made
    with dataset.open(out) as ds:
        for i, scene in enumerate(ds):
            points, pixel = _v1_cloud(scene.depth, scene.K)
            assert (scene.depth == 0).any()  # dropouts and the image border: not every pixel has a point
            assert scene.points.dtype == np.float32 and scene.pixel.dtype == np.int32
            assert scene.points.tobytes() == points.tobytes() and scene.pixel.tobytes() == pixel.tobytes()
            fresh, _ = make_scene(setup, i)  # the same from the generator, before any file
            assert fresh.points.tobytes() == points.tobytes()


def test_cloud_is_computed_once_per_scene_and_a_cropped_view_keeps_its_own(made):
    with dataset.open(made[0]) as ds:
        scene = ds[0]
        assert "points" not in {k for k, v in vars(scene).items() if v is not None}  # nothing computed yet
        assert scene.points is scene.points and scene.pixel is scene.pixel
        view = replace(scene, points=scene.points[:5], pixel=scene.pixel[:5])
        assert view.points.shape == (5, 3) and np.array_equal(view.pixel, scene.pixel[:5])
        assert len(scene.points) > 5 and view.depth is scene.depth


def test_version_1_files_are_still_read(made, tmp_path):
    v1 = tmp_path / "v1.h5"
    _to_version_1(made[0], v1)
    with dataset.open(made[0]) as new, dataset.open(v1) as old:
        assert old.attrs["format_version"] == 1 and len(old) == len(new)
        for a, b in zip(old, new):
            assert a.depth_clean is None and b.depth_clean is not None
            assert np.array_equal(a.points, b.points[::2]) and np.array_equal(a.pixel, b.pixel[::2])
            assert np.array_equal(a.depth, b.depth) and a.gt_object == b.gt_object


def test_other_versions_and_resume_across_versions_are_refused(made, tmp_path):
    bad = tmp_path / "v4.h5"
    _to_version_1(made[0], bad)
    with h5py.File(bad, "a") as f:
        f.attrs["format_version"] = 4
    with pytest.raises(UsageError, match="format_version 4 is not supported"):
        dataset.open(bad)
    setup = made[1]
    out = tmp_path / "r.h5"
    with dataset.DatasetWriter(out, setup.config, setup.models, 2):
        pass
    with h5py.File(tmp_path / "r.h5.parts" / "meta.h5", "a") as f:
        f.attrs["format_version"] = 1
    with pytest.raises(UsageError, match="format_version 1"):
        dataset.DatasetWriter(out, setup.config, setup.models, 2, resume=True)


def test_info_shows_bytes_per_scene_by_array(made):
    shown = subprocess.run([sys.executable, "-m", "binsim.cli", "info", str(made[0])], capture_output=True,
                           text=True, check=True).stdout
    line = next(x for x in shown.splitlines() if "bytes per frame" in x)
    with h5py.File(made[0], "r") as f:
        depth = np.mean([g["frames/000/captures/00/depth"].id.get_storage_size() for g in f["scenes"].values()])
    assert f"depth {depth / 1e3:,.1f} kB" in line and "depth_clean" in line and "instance" in line
    assert "format_version 3" in shown


def test_a_dataset_records_the_kernels_it_was_computed_with(made):
    with h5py.File(made[0], "r") as f:
        kernels = json.loads(f.attrs["kernels"])
    assert set(kernels) == {"blas", "numpy_simd"} and kernels["numpy_simd"]
    assert kernels["blas"] and all(b.startswith("openblas ") for b in kernels["blas"])
    if "OPENBLAS_CORETYPE" in os.environ:  # tests/conftest.py pins these on AVX2 machines
        assert all(b.endswith(" " + os.environ["OPENBLAS_CORETYPE"]) for b in kernels["blas"])
        assert not set(os.environ.get("NPY_DISABLE_CPU_FEATURES", "").split()) & set(kernels["numpy_simd"])
