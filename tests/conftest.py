"""Shared fixtures: tiny configs and a small user mesh, so tests stay fast."""

import numpy as np
import pytest
import trimesh

from binsim import config

TINY_CAMERA = ["camera.width=320", "camera.height=256", "camera.fx=412.5", "camera.fy=412.5",
               "camera.cx=159.5", "camera.cy=127.5"]


def stored(model):
    """An ``ObjectModel`` as a dataset stores it (``StoredObject``), without writing a file."""
    from binsim.dataset import StoredObject

    return StoredObject.from_model(model)


def tiny_config(*sets, count=(3, 3)):
    """A resolved scene config with a 320x256 camera and a fixed part count."""
    return config.resolve(None, TINY_CAMERA + [f"count=[{count[0]}, {count[1]}]", *sets])


@pytest.fixture
def tiny():
    return tiny_config


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory):
    """Three tiny conrod scenes, as a dataset file (shared: tests only read it)."""
    from binsim.generate import generate, make_setup
    from binsim.objects import load_object

    path = tmp_path_factory.mktemp("data") / "conrod.h5"
    setup = make_setup(tiny_config(count=(3, 3)), [load_object("conrod", n_points=500)])
    generate(setup, path, 3)
    return path


@pytest.fixture
def bracket_stl(tmp_path):
    """A concave L-shaped bracket (mm) written as STL, without a sidecar."""
    a = trimesh.creation.box([120, 30, 12])
    b = trimesh.creation.box([30, 80, 12])
    b.apply_translation([45, 25, 0])
    mesh = trimesh.boolean.union([a, b], engine="manifold")
    path = tmp_path / "bracket.stl"
    mesh.export(path)
    return path


def point_mesh_distances(points, vertices, faces):
    """Unsigned distance of each point to a triangle mesh (Open3D, exact)."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(vertices, np.float32)),
                        o3d.core.Tensor(np.asarray(faces, np.uint32)))
    return scene.compute_distance(o3d.core.Tensor(np.asarray(points, np.float32))).numpy()
