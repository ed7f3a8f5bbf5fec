"""Shared fixtures: tiny configs and a small user mesh, so tests stay fast."""

import os
import sys


def _same_kernels_on_every_x86():
    """Pin OpenBLAS's kernels and numpy's SIMD loops to the AVX2 ones, before numpy loads.

    A pile is chaotic: one matrix product rounded otherwise settles it differently (OpenBLAS picks
    its kernels by CPU: Haswell on an AVX2 EPYC, AVX-512 ones on a Xeon that has them), so the
    golden piles of test_simulate held on one kind of CI machine and not on the other. Every x86 CPU
    with AVX2 and FMA runs these, Intel and AMD alike; the variables reach the tests' child
    processes too. docs/reliability.md, "Determinism across machines".
    """
    if "numpy" in sys.modules:
        raise RuntimeError("tests/conftest.py must run before numpy is imported: it pins numpy's kernels")
    try:
        with open("/proc/cpuinfo") as f:
            flags = next(line for line in f if line.startswith("flags")).split()
    except (OSError, StopIteration):
        return
    if {"avx2", "fma"} <= set(flags):
        os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
        os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")


_same_kernels_on_every_x86()

import numpy as np  # noqa: E402 - after the kernels are pinned
import pytest  # noqa: E402
import trimesh  # noqa: E402

from binsim import config  # noqa: E402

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


# A real browser for tests of HTML pages: Debian's Chromium driven by playwright (no browser download).
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="session")
def browser():
    """A headless Chromium (playwright ``Browser``); skipped without one, failed if BINSIM_REQUIRE_BROWSER=1."""
    import os
    from pathlib import Path

    def unavailable(why):
        if os.environ.get("BINSIM_REQUIRE_BROWSER") == "1":
            pytest.fail(f"{why} (BINSIM_REQUIRE_BROWSER=1)")
        pytest.skip(why)

    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        unavailable("playwright is not installed (pip install -e '.[test]')")
    if not Path(CHROMIUM).exists():
        unavailable(f"no {CHROMIUM} (apt-get install chromium)")
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture
def browser_page_check(browser):
    """``check(path, ready=None, evaluate=None, screenshot=None) -> dict``: open a local HTML file in Chromium.

    Every request that is not for the file itself or a ``data:`` URI is recorded and aborted, so
    a page that fetches anything (a CDN script, a font) shows it. ``ready`` is a JavaScript
    expression waited for (30 s) after the load event; ``evaluate`` maps names to JavaScript
    expressions evaluated after that. Returns ``console_errors``, ``page_errors`` (uncaught
    exceptions), ``failed_requests``, ``outside_requests`` and ``values`` (the evaluations).
    """

    def check(path, ready=None, evaluate=None, screenshot=None, viewport=(1400, 900)):
        from pathlib import Path

        url = Path(path).resolve().as_uri()
        found = {"console_errors": [], "page_errors": [], "failed_requests": [], "outside_requests": []}

        def route(r):
            if r.request.url == url or r.request.url.startswith("data:"):
                r.continue_()
            else:
                found["outside_requests"].append(r.request.url)
                r.abort()

        context = browser.new_context(viewport={"width": viewport[0], "height": viewport[1]})
        try:
            context.route("**/*", route)
            page = context.new_page()
            page.on("console", lambda m: m.type == "error" and found["console_errors"].append(m.text))
            page.on("pageerror", lambda e: found["page_errors"].append(str(e)))
            page.on("requestfailed", lambda r: found["failed_requests"].append(f"{r.url[:200]}: {r.failure}"))
            page.on("request", lambda r: r.url != url and not r.url.startswith("data:")
                    and found["outside_requests"].append(r.url))
            page.goto(url, wait_until="load")
            if ready:
                page.wait_for_function(ready, timeout=30_000)
            found["values"] = {name: page.evaluate(js) for name, js in (evaluate or {}).items()}
            if screenshot:
                page.screenshot(path=str(screenshot))
        finally:
            context.close()
        found["outside_requests"] = sorted(set(found["outside_requests"]))
        return found

    return check
