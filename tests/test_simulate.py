import numpy as np
import open3d as o3d
import pytest
import trimesh

from binsim import simulate
from binsim.objects import load_object
from conftest import point_mesh_distances, tiny_config


@pytest.fixture
def bracket(bracket_stl, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "cache"))
    return load_object(bracket_stl, units="mm", n_points=2000)


def _scene_of(meshes):
    scene = o3d.t.geometry.RaycastingScene()
    for m in meshes:
        scene.add_triangles(o3d.core.Tensor(m.vertices.astype(np.float32)), o3d.core.Tensor(m.faces.astype(np.uint32)))
    return scene


def check_pile(model_of, T_world_object, cfg, samples=20000, float_tol=0.003):
    """Assert a settled pile is physically sane; return the worst penetration (m).

    ``samples`` points per part are tested (1500 on a 0.5 m crankshaft miss its contact by
    3 mm); a part floats if none is within ``float_tol`` of anything else.
    """
    inner = np.array(cfg["bin"]["inner"])
    placed = []
    for m, T in zip(model_of, T_world_object):
        mesh = m.mesh.copy()
        mesh.apply_transform(T)
        placed.append(mesh)
    bin_mesh = simulate.box_bin(cfg["bin"]["inner"], cfg["bin"]["wall"])
    worst = 0.0
    for k, mesh in enumerate(placed):
        v = mesh.vertices
        # Not into a wall or the floor (2 mm slack). Depth inside a wall, not distance outside
        # the inner box: a crankshaft lying over the rim reaches below it outside the bin.
        into_wall = simulate.wall_depth(v, inner, cfg["bin"]["wall"]).max()
        assert into_wall <= 0.002, f"part {k} pokes {into_wall * 1000:.2f} mm into a wall"
        assert v[:, 2].min() >= -0.002, f"part {k} sinks into the floor"
        # Only parts whose boxes come within float_tol can touch or be the nearest within it.
        others = [p for j, p in enumerate(placed) if j != k and np.all(p.bounds[0] < mesh.bounds[1] + float_tol)
                  and np.all(mesh.bounds[0] < p.bounds[1] + float_tol)]
        pts = mesh.sample(samples, seed=k).astype(np.float32)
        if others:
            # Inside/outside by a vote of 7 rays: a single ray's parity misfires now and then.
            sd = _scene_of(others).compute_signed_distance(o3d.core.Tensor(pts), nsamples=7).numpy()
            worst = max(worst, -sd.min())
        # Not floating: some point touches the bin or another part.
        gap = _scene_of(others + [bin_mesh]).compute_distance(o3d.core.Tensor(pts)).numpy().min()
        assert gap < float_tol, f"part {k} floats {gap * 1000:.1f} mm above everything"
    assert worst <= 0.002, f"parts interpenetrate by {worst * 1000:.2f} mm"
    return worst


def test_body_pose_round_trips_through_the_centre_of_mass_frame(bracket):
    cfg = tiny_config()
    world = simulate._World(cfg["physics"])
    world.add_bin(cfg["bin"])
    try:
        mass, inertia, T_mesh_com = simulate.inertial_frame(bracket)
        # The bracket's centre of mass is well away from its mesh origin.
        assert np.linalg.norm(T_mesh_com[:3, 3]) > 0.005
        T = np.eye(4)
        T[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
        T[:3, 3] = [0.1, -0.05, 0.5]
        body = world.add(bracket, T)
        assert np.allclose(world.pose(body, bracket), T, atol=1e-6)
        com = world.com(body)
        assert np.allclose(com, (T @ T_mesh_com)[:3, 3], atol=1e-6)
        assert np.isclose(mass, bracket.mesh.volume * bracket.density)
    finally:
        world.p.disconnect()


@pytest.mark.parametrize("freeze", ["true", "false"])
def test_drop_settles_a_sane_pile(bracket, freeze):
    cfg = tiny_config(f"physics.freeze_at_rest={freeze}")
    result = simulate.drop([bracket] * 8, cfg["bin"], cfg["physics"], np.random.default_rng(3))
    assert result.settled and result.n_dropped == 0
    assert result.T_world_object.shape == (8, 4, 4)
    R = result.T_world_object[:, :3, :3]
    assert np.allclose(R @ R.transpose(0, 2, 1), np.eye(3), atol=1e-6)
    check_pile([bracket] * 8, result.T_world_object, cfg)


# The thesis counts of the built-in parts, full size in the default bin.
THESIS = {"conrod": 30, "brake_disc": 15, "pipe": 30, "crankshaft": 10}


@pytest.mark.parametrize("part", sorted(THESIS))
def test_full_piles_of_the_builtin_parts_settle_sanely(part):
    cfg = tiny_config()
    model = load_object(part, n_points=256)
    result = simulate.drop([model] * THESIS[part], cfg["bin"], cfg["physics"], np.random.default_rng(0))
    assert result.settled
    assert len(result.T_world_object) >= THESIS[part] - 3
    # Parts rest on their convex hulls, which bridge the meshes' concavities by up to about
    # 3.5 mm (measured): "floating" gets that slack, and fewer samples keep the test quick.
    check_pile([model] * len(result.T_world_object), result.T_world_object, cfg, samples=4000, float_tol=0.005)


def test_a_frozen_part_keeps_its_pose_and_holds_others(bracket):
    cfg = tiny_config()
    world = simulate._World(cfg["physics"])
    world.add_bin(cfg["bin"])
    try:
        T = np.eye(4)
        T[:3, 3] = [0.0, 0.0, 0.05]
        body = world.rebuild(world.add(bracket, T), bracket, static=True)
        assert np.allclose(world.pose(body, bracket), T, atol=1e-12)
        T_top = T.copy()
        T_top[2, 3] = 0.1
        top = world.add(bracket, T_top)
        for _ in range(240):
            world.p.stepSimulation()
        assert np.allclose(world.pose(body, bracket), T, atol=1e-12)
        # The dropped bracket lies on the frozen one (12 mm thick), not through it.
        assert abs(world.pose(top, bracket)[2, 3] - (0.05 + 0.012)) < 0.003
    finally:
        world.p.disconnect()


def test_a_part_falling_past_the_bin_is_removed_without_waiting(bracket):
    cfg = tiny_config()
    world = simulate._World(cfg["physics"])
    world.add_bin(cfg["bin"])
    try:
        inside, outside = np.eye(4), np.eye(4)
        inside[:3, 3] = [0.0, 0.0, 0.05]
        outside[:3, 3] = [1.0, 0.0, 0.05]
        bodies = {0: world.add(bracket, inside), 1: world.add(bracket, outside)}
        steps, settled = world.settle(bodies, [bracket] * 2, cfg["physics"], cfg["physics"]["max_time"], 0.0)
        assert settled and list(bodies) == [0]
        assert steps * cfg["physics"]["timestep"] < 1.0
    finally:
        world.p.disconnect()


def test_drop_is_deterministic(bracket):
    cfg = tiny_config()
    a = simulate.drop([bracket] * 4, cfg["bin"], cfg["physics"], np.random.default_rng(5))
    b = simulate.drop([bracket] * 4, cfg["bin"], cfg["physics"], np.random.default_rng(5))
    assert np.array_equal(a.T_world_object, b.T_world_object)


def test_parts_that_land_outside_are_removed_and_counted(bracket):
    # A bin barely larger than the part: with 6 parts some must end on the rim or outside.
    cfg = tiny_config("bin.inner=[0.14, 0.14, 0.03]")
    result = simulate.drop([bracket] * 6, cfg["bin"], cfg["physics"], np.random.default_rng(0))
    assert result.n_dropped > 0 and result.settled
    assert len(result.T_world_object) + result.n_dropped == 6
    lo, hi = simulate.bin_bounds(cfg["bin"])
    for T in result.T_world_object:
        com = (T @ simulate.inertial_frame(bracket)[2])[:3, 3]
        assert np.all(com[:2] > lo[:2]) and np.all(com[:2] < hi[:2])


def test_a_bin_mesh_replaces_the_box(bracket, tmp_path):
    # A tray mesh (floor and low walls) given as a file, as a user with their own bin would.
    mesh_path = tmp_path / "tray.stl"
    simulate.box_bin([0.4, 0.3, 0.08], 0.01).export(mesh_path)
    cfg = tiny_config(f"bin.mesh={mesh_path}")
    from binsim.generate import make_setup
    setup = make_setup(cfg, [bracket])
    result = simulate.drop([bracket] * 4, cfg["bin"], cfg["physics"], np.random.default_rng(2), setup.bin_mesh)
    assert result.settled and len(result.T_world_object) + result.n_dropped == 4
    for T in result.T_world_object:
        v = bracket.mesh.vertices @ T[:3, :3].T + T[:3, 3]
        assert v[:, 2].min() > -0.002  # resting on the tray's floor, not fallen through
        assert np.all(np.abs(v[:, :2]) < [0.21, 0.16])



@pytest.fixture
def far_conrod(tmp_path):
    """The built-in conrod with its mesh and hulls moved 0.7 m along x: its origin far off its geometry."""
    from dataclasses import replace
    from binsim import collision

    model = load_object("conrod", n_points=64)
    shift = np.array([0.7, 0.0, 0.0])
    hulls = [h + shift / model.scale for h in simulate.read_hulls(model.collision_file)]
    collision.save_hulls(tmp_path / "far.convex.obj", hulls, "far")
    return replace(model, mesh=model.mesh.copy().apply_translation(shift), collision_file=tmp_path / "far.convex.obj")


def test_a_part_far_from_its_origin_is_spawned_over_the_bin(far_conrod):
    cfg = tiny_config()
    result = simulate.drop([far_conrod] * 6, cfg["bin"], cfg["physics"], np.random.default_rng(0))
    assert result.settled and result.n_dropped == 0 and len(result.T_world_object) == 6
    # Ground truth stays in the mesh frame: the placed meshes lie in the bin, not 0.7 m off.
    check_pile([far_conrod] * 6, result.T_world_object, cfg, samples=4000)
    again = simulate.drop([far_conrod] * 6, cfg["bin"], cfg["physics"], np.random.default_rng(0))
    assert np.array_equal(again.T_world_object, result.T_world_object)


def test_a_part_far_from_its_origin_is_laid_on_its_footprint(far_conrod):
    cfg = tiny_config()
    area = np.array([0.5, 0.4])
    layout = dict(type="table", min_gap=0.01, drop_height=0.005, area=area.tolist())
    with simulate.Pile.drop([far_conrod] * 3, layout, None, cfg["table"], cfg["physics"], np.random.default_rng(1)) as pile:
        assert pile.ids == [0, 1, 2] and pile.initial.settled
        for T in pile.poses():
            v = far_conrod.mesh.vertices @ T[:3, :3].T + T[:3, 3]
            assert np.all(np.abs(v[:, :2]) <= area / 2 + 0.005)  # on the area (a part may slide a little)
            assert -SINK <= v[:, 2].min() <= CONTACT  # lying on the table


# Contact tolerance (m) of resting parts on their exact meshes; Bullet's margin made it 1-2 mm.
CONTACT = 2e-4
# Penetration bound (m): piles with the margin penetrated 0-0.3 mm; exact hulls with one solver
# step a timestep sank up to 3 mm, with physics.substeps 4 at most 0.11 mm (docs/physics.md).
SINK = 3e-4
# Hulls (padded by Bullet's margin) this close touch as far as the physics is concerned (m).
TOUCH = 1e-4
BUILTIN = ["bar", "brake_disc", "conrod", "crankshaft", "double_gear", "hollow_gear", "l_support", "large_gear",
           "pipe", "shaft", "small_gear"]


def _mesh_gap(model, Ta, Tb, on_a, on_b, radius=0.01, samples=200_000):
    """Least distance (m) between two placed copies of a mesh about where their hulls touch
    (``on_a``, ``on_b``: the touching points on each hull, world m): dense surface samples of each
    within ``radius``, and the mesh point nearest its hull's touching point, to the other mesh
    (samples alone gave 0.28 mm for a crankshaft pair 0.05 mm apart: an edge contact between samples)."""
    local = np.vstack([model.mesh.vertices, model.mesh.sample(samples, seed=0)])
    a, b = model.mesh.copy().apply_transform(Ta), model.mesh.copy().apply_transform(Tb)
    gaps = []
    for T, mine, other, near in ((Ta, a, b, on_a), (Tb, b, a, on_b)):
        pts = local @ T[:3, :3].T + T[:3, 3]
        pts = np.vstack([pts[np.linalg.norm(pts - near, axis=1) < radius], mine.nearest.on_surface([near])[0]])
        gaps.append(point_mesh_distances(pts, other.vertices, other.faces).min())
    return min(gaps)


def _touching(pile):
    """(parts whose hulls touch the floor, {pair of parts whose hulls touch: the touching points on
    the first's and on the second's hull, world m})."""
    world = pile._world
    p, k, bodies = world.p, world.k, {i: pile._bodies[i] for i in pile.ids}
    floor = [i for i, b in bodies.items()
             if any(abs(c[6][2]) < TOUCH * k and abs(c[7][2]) > 0.9 for c in p.getClosestPoints(b, world.static, TOUCH * k))]
    pairs = {}
    for i in bodies:
        for j in bodies:
            points = p.getClosestPoints(bodies[i], bodies[j], TOUCH * k) if i < j else ()
            if points:
                c = min(points, key=lambda c: c[8])
                pairs[i, j] = (np.divide(c[5], k), np.divide(c[6], k))
    return floor, pairs


def _standoff(model, hulls, T, point):
    """How far the convex decomposition ``hulls`` (the model's, metres) stands off the mesh (m) where
    it is nearest ``point`` (world, m): the mesh distance of the hull surface's nearest point, the
    part placed at ``T``."""
    local = (np.asarray(point) - T[:3, 3]) @ T[:3, :3]
    on_hull = hulls.nearest.on_surface(local[None])[0]  # (1, 3)
    return float(point_mesh_distances(on_hull, model.mesh.vertices, model.mesh.faces)[0])


@pytest.mark.parametrize("part", BUILTIN)
def test_resting_parts_touch_the_floor_and_each_other(part):
    # A small pile in a bin sized to the part, so parts lie on the floor and against each other;
    # the default physics.
    model = load_object(part, n_points=64)
    d = model.diameter
    cfg = tiny_config(f"bin.inner=[{2 * d:.4f}, {1.5 * d:.4f}, {d:.4f}]")
    with simulate.Pile.drop([model] * 4, "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(0)) as pile:
        assert pile.initial.settled
        poses = dict(zip(pile.ids, pile.poses()))
        floor, pairs = _touching(pile)
    assert floor and pairs
    for i in floor:
        low = (model.mesh.vertices @ poses[i][:3, :3].T + poses[i][:3, 3])[:, 2].min()
        assert -SINK <= low <= CONTACT, f"part {i} rests {low * 1000:.2f} mm off the floor"
    hulls = trimesh.load(model.collision_file, force="mesh").apply_scale(model.scale)  # one nearest-point tree
    for (i, j), (on_i, on_j) in pairs.items():
        # The physics makes hulls touch; the meshes are then as far apart as the hulls stand off
        # them there (the conrod's pockets and the brake disc's vents are bridged, up to 8 mm off;
        # the crankshaft's webs up to 0.22 mm, docs/physics.md). Bullet's margin adds 2 mm: with
        # exact_contact false this fails on every built-in part tried.
        allowed = CONTACT + _standoff(model, hulls, poses[i], on_i) + _standoff(model, hulls, poses[j], on_j)
        gap = _mesh_gap(model, poses[i], poses[j], on_i, on_j)
        assert gap <= allowed, (f"parts {i} and {j} touch by their hulls but are {gap * 1000:.2f} mm apart "
                                f"(hull standoff allows {allowed * 1000:.2f})")
    assert check_pile([model] * len(poses), list(poses.values()), cfg, samples=5000) <= SINK


def test_without_exact_contact_parts_keep_bullets_margin():
    # physics.exact_contact false reproduces piles made before it was the default: 1 mm above the floor.
    model = load_object("shaft", n_points=64)
    d = model.diameter
    cfg = tiny_config(f"bin.inner=[{2 * d:.4f}, {1.5 * d:.4f}, {d:.4f}]", "physics.exact_contact=false",
                      "physics.substeps=1")
    with simulate.Pile.drop([model] * 3, "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(0)) as pile:
        poses = dict(zip(pile.ids, pile.poses()))
        floor, _ = _touching(pile)
    assert floor
    for i in floor:
        low = (model.mesh.vertices @ poses[i][:3, :3].T + poses[i][:3, 3])[:, 2].min()
        assert 0.0008 < low < 0.0011


def test_wall_depth_measures_inside_a_wall_not_beyond_it():
    inner, wall = [0.4, 0.3, 0.2], 0.02
    points = [[0.0, 0.0, 0.1],  # in the bin
              [0.205, 0.0, 0.1],  # 5 mm into the +x wall
              [0.0, -0.16, 0.19],  # mid -y wall, 10 mm below the rim
              [0.23, 0.0, 0.19],  # beyond the wall's outer face, below the rim: over the rim, not in it
              [0.0, 0.0, -0.01]]  # in the floor: not a wall
    assert np.allclose(simulate.wall_depth(np.array(points), inner, wall), [0.0, 0.005, 0.01, 0.0, 0.0])


STACK = "bin.inner=[0.2, 0.16, 0.15]"  # 8 brackets in it lie on each other


@pytest.mark.parametrize("freeze", ["true", "false"])
def test_picks_resettle_the_pile_from_where_it_is(bracket, freeze):
    cfg = tiny_config(STACK, f"physics.freeze_at_rest={freeze}")
    with simulate.Pile.drop([bracket] * 8, "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(1)) as pile:
        assert pile.ids == list(range(8)) and pile.initial.settled
        check_pile([bracket] * 8, pile.poses(), cfg, samples=5000)
        picked = []
        for _ in range(3):
            # Take the lower of the touching pair whose heights differ most: a part another lies
            # on, which must move by physics. (The lowest part may only touch its neighbours'
            # sides: taken, they shifted by 0.5 mm.)
            before = dict(zip(pile.ids, pile.poses()))
            z = dict(zip(pile.ids, pile.centres_of_mass()[:, 2]))
            low = min(max(_touching(pile)[1], key=lambda pair: abs(z[pair[0]] - z[pair[1]])), key=z.get)
            change = pile.remove(low)
            picked.append(low)
            assert change.removed == (low,) and change.escaped == () and change.settled
            assert pile.ids == sorted(set(range(8)) - set(picked))  # ids persist, none reused
            moved = max(np.linalg.norm(T[:3, 3] - before[i][:3, 3]) for i, T in zip(pile.ids, pile.poses()))
            assert moved > 0.001, "nothing moved after a supporting part was taken"
            check_pile([bracket] * len(pile.ids), pile.poses(), cfg, samples=5000)
        assert pile.settle_steps == change.settle_steps and pile.n_dropped == 0


def test_pile_drop_gives_the_result_of_drop(bracket):
    # Pile.drop and drop() are one path: the same spawn, settle and escapes.
    cfg = tiny_config(STACK)
    result = simulate.drop([bracket] * 5, cfg["bin"], cfg["physics"], np.random.default_rng(4))
    with simulate.Pile.drop([bracket] * 5, {"type": "bin"}, cfg["bin"], None, cfg["physics"],
                            np.random.default_rng(4)) as pile:
        assert np.array_equal(pile.initial.T_world_object, result.T_world_object)
        assert np.array_equal(pile.poses(), result.T_world_object)
        assert (pile.initial.settle_steps, pile.n_dropped) == (result.settle_steps, result.n_dropped)


def test_sequences_are_deterministic(bracket):
    cfg = tiny_config(STACK)
    T_on = np.eye(4)
    T_on[:3, 3] = [0.0, 0.0, 0.0125]

    def run():
        states = []
        with simulate.Pile.drop([bracket] * 6, "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(7)) as pile:
            states.append(pile.poses())
            pile.remove(pile.ids[2])
            states.append(pile.poses())
            pile.mount(pile.ids[0], pile.ids[1], T_on)
            states.append(pile.poses())
            pile.remove(pile.ids[-1])
            states.append(pile.poses())
            pile.remove(pile.ids[1])  # the partner: both go
            states.append(pile.poses())
        return states

    a, b = run(), run()
    assert [len(s) for s in a] == [6, 5, 5, 4, 2]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))


def test_parts_that_escape_while_resettling_are_removed_and_reported(bracket):
    # Weld a part far out over the rim: the pair tips out of the bin while settling again.
    cfg = tiny_config("bin.inner=[0.3, 0.3, 0.05]")
    with simulate.Pile.drop([bracket] * 3, "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(0)) as pile:
        T_world_far = np.eye(4)
        T_world_far[:3, 3] = [0.6, 0.0, 0.3]
        T_onto_part = np.linalg.inv(pile.pose(1)) @ T_world_far
        change = pile.mount(0, 1, T_onto_part)
        assert change.escaped == (0, 1) and change.removed == ()
        assert pile.ids == [2] and pile.n_dropped == 2 and pile.mounts == {}


def test_a_closed_pile_is_closed_once(bracket):
    cfg = tiny_config()
    pile = simulate.Pile.drop([bracket], "bin", cfg["bin"], None, cfg["physics"], np.random.default_rng(0))
    pile.close()
    pile.close()
    with pytest.raises(ValueError, match="layout type"):
        simulate.Pile.drop([bracket], "shelf", cfg["bin"], None, cfg["physics"], np.random.default_rng(0))

@pytest.mark.parametrize("case", ["bin", "mixed_nofreeze", "escapes", "mesh", "stack"])
def test_bin_drop_is_bit_identical_to_the_original_code(case):
    g = GOLDEN[case]
    bin_cfg, physics_cfg = dict(GOLDEN_BIN, **g["bin"]), dict(GOLDEN_PHYSICS, **g["physics"])
    models = {name: load_object(name, n_points=64) for name in set(g["parts"])}
    bin_mesh = simulate.box_bin([0.4, 0.3, 0.08], 0.01) if g["mesh"] else None
    result = simulate.drop([models[n] for n in g["parts"]], bin_cfg, physics_cfg,
                           np.random.default_rng(g["seed"]), bin_mesh)
    assert (result.n_dropped, result.settle_steps, result.settled) == (g["n_dropped"], g["settle_steps"], g["settled"])
    assert result.instance_model.tolist() == g["keep"]
    expected = np.array(g["poses"]).reshape(-1, 3, 4)
    diff = np.abs(result.T_world_object[:, :3, :] - expected).max()
    assert np.array_equal(result.T_world_object[:, :3, :], expected), f"poses differ by up to {diff:.3g}"
    assert np.array_equal(result.T_world_object[:, 3, :], np.tile([0, 0, 0, 1.0], (len(expected), 1)))


# The bin and physics sections of configs/scene/default.yaml at commit 3490730, pinned so that a
# change of the defaults does not change what the golden cases compute.
GOLDEN_BIN = dict(inner=[0.80, 0.60, 0.30], wall=0.02, mesh=None, friction=0.5)
GOLDEN_PHYSICS = dict(timestep=0.0041666667, solver_iterations=10, rolling_friction=0.001, max_time=6.0,
                      settle_window=0.3, freeze_at_rest=True, settle_linear=0.02, settle_angular=0.2,
                      spawn_clearance=0.002, max_spawn_attempts=200)
# Poses computed by drop() since issue 16 spawns parts by their centre of mass: datasets depend
# on drop() giving these for the bin layout, bit for bit, with the kernels tests/conftest.py pins
# (mixed_nofreeze re-pinned 2026-12-21 with them: the earlier Intel Xeon CI machines settled it in
# 444 steps, an AMD EPYC takes 450; OpenBLAS's kernel choice alone changes such piles). Each case: parts,
# changes to GOLDEN_BIN and GOLDEN_PHYSICS, seed, whether the bin is given as a mesh; then
# n_dropped, settle_steps, settled, kept parts and the top three rows of each kept part's
# T_world_object.
GOLDEN = {
    "bin": dict(parts=["conrod"] * 5, bin={}, physics={}, seed=7, mesh=False,
                n_dropped=0, settle_steps=234, settled=True, keep=[0, 1, 2, 3, 4], poses=[
        [-0.7540581762406713, -0.6568076330585493, 7.865865953878321e-07, -0.04651530376532163,
         0.6568076330588893, -0.7540581762407365, 2.7161684661677e-07, 0.22347417180205179,
         4.14732035448371e-07, 7.214509839086161e-07, 0.9999999999996539, 0.012989973640165022],
        [0.8704474743931021, -0.49226130626690406, -2.5982129753746155e-05, 0.3076737511255186,
         0.49226130693947345, 0.8704474735427157, 3.864382205863885e-05, 0.10232564672631894,
         3.5932208756759973e-06, -4.642741446148869e-05, 0.999999998915792, 0.012989810475424761],
        [0.06715862758861489, -0.9977422778391704, -0.00025642292734495166, -0.024685232799446313,
         0.9977423107139682, 0.0671586221943982, 2.959900835260365e-05, 0.027695193060369407,
         -1.2311171515966143e-05, -0.00025783183282813684, 0.9999999666855901, 0.012987644439438487],
        [-0.9019955068055177, -0.4317454176852422, -3.233150433080709e-06, -0.21328742704343115,
         0.43174541769730473, -0.9019955067767865, -7.201959040154385e-06, 0.044876483585058566,
         1.931256505712397e-07, -7.892032578625285e-06, 0.9999999999688394, 0.012989973054944632],
        [-0.4437472890083365, 0.8961519645112548, -6.088391683130473e-07, 0.042414330621974056,
         -0.8961519645114268, -0.4437472890080279, 5.79625946645112e-07, -0.1029213845678794,
         2.4926220038689557e-07, 8.028198592178998e-07, 0.9999999999996467, 0.012990017629238201],
    ]),
    "mixed_nofreeze": dict(parts=["pipe", "conrod", "pipe", "conrod"], bin={}, physics=dict(freeze_at_rest=False), seed=8, mesh=False,
                n_dropped=0, settle_steps=450, settled=True, keep=[0, 1, 2, 3], poses=[
        [-0.07056757842504766, 0.15765902267214887, 0.9849689586201628, -0.15654046723075524,
         0.40240452022701717, -0.8990186046725871, 0.1727314405469327, 0.11922381949723214,
         0.9127380889258916, 0.4085452007093184, -1.137487036780965e-06, 0.03113796955863509],
        [0.7958367112568866, -0.6055112952521174, -1.8382763828143145e-05, -0.06608261375951563,
         0.6055112954744681, 0.7958367112310573, 1.0476937012503129e-05, -0.11127363560909605,
         8.28577460761106e-06, -1.9468902236056195e-05, 0.999999999776154, 0.012989725033618338],
        [0.13171440728829384, 0.11433897165525314, -0.9846714754036054, 0.2789237150528539,
         -0.7436060669599395, -0.645467219684907, -0.17441928073640894, -0.03825465394843311,
         -0.6555160807280502, 0.7551812152543623, 5.820747986328682e-06, 0.031135560000633774],
        [-0.9999568918395955, -0.009285174104082996, 2.08630477636895e-06, -0.3049981401913551,
         0.009285174112732624, -0.9999568918329751, 4.17519519383137e-06, -0.1064630606676715,
         2.0474474253009297e-06, 4.1943869119480455e-06, 0.9999999999891077, 0.012989918041887623],
    ]),
    "escapes": dict(parts=["conrod"] * 5, bin=dict(inner=[0.24, 0.12, 0.03]), physics={}, seed=0, mesh=False,
                n_dropped=0, settle_steps=258, settled=True, keep=[0, 1, 2, 3, 4], poses=[
        [0.8683795822258373, -0.4821171254599532, -0.11610330964926044, 0.039969869798796465,
         0.46713781204206734, 0.8738536402370174, -0.1347667614995018, 0.020244424648777987,
         0.16643066344225874, 0.06279245800846829, 0.9840517981709217, 0.031368836969074804],
        [-0.710186032148843, -0.615437556534198, 0.3418660757488208, 0.07979766344059078,
         0.7039350994045253, -0.6280360976518133, 0.3317318734650368, 0.05906614323505514,
         0.010543982502994688, 0.4762428729687177, 0.8792505617737634, 0.07542503282544374],
        [-0.3548913338162956, -0.9232384172416424, 0.14725137049018558, 0.0407651107726563,
         0.9056639605777697, -0.3004140700400625, 0.29920591075804703, 0.03933832505276949,
         -0.23200200794966955, 0.23954584415328883, 0.9427581115303171, 0.06543480661860851],
        [0.9116212881172439, -0.30818375131242265, 0.27197316499695207, 0.019853916597277733,
         -0.36488818295969594, -0.30217901454488455, 0.8806500196474496, -0.01806201333847368,
         -0.18921744366687748, -0.9020590992810199, -0.38792543151549996, 0.05599201329188261],
        [-0.5976701294356358, 0.08536584747242118, 0.7971844758057611, 0.0443955376273747,
         -0.793014720484612, 0.08336719327009881, -0.6034712621003416, 0.033949313892256916,
         -0.11797486798086852, -0.992855771585975, 0.01787029247984851, 0.10668161745065902],
    ]),
    "mesh": dict(parts=["conrod"] * 3, bin={}, physics={}, seed=2, mesh=True,
                n_dropped=0, settle_steps=198, settled=True, keep=[0, 1, 2], poses=[
        [0.19161464466329392, -0.9738500943625613, -0.12206482564846419, -0.02057308527665023,
         -0.976539883037256, -0.20162224214097696, 0.07561962914235543, -0.05795767161532681,
         -0.0982531668097355, 0.1047113421940318, -0.9896372315286964, 0.047895711183558884],
        [0.9880868032680192, -0.12626430228923968, 0.087987471693408, -0.08221295249601782,
         -0.08759022566728966, 0.008705600793528844, 0.9961185496126338, -0.016229499556132076,
         -0.12654019746760328, -0.9919584358642429, -0.0024576294726318896, 0.027466913388522175],
        [0.36518420337867624, 0.9309352810785974, 6.7671777525235044e-06, 0.055946526365889815,
         -0.9309352811031769, 0.36518420337038904, 2.4664638040543795e-06, -0.0381506596661968,
         -1.7514824192356547e-07, -7.2005181427665715e-06, 0.999999999974061, 0.013989977610067438],
    ]),
    "stack": dict(parts=["conrod"] * 10, bin=dict(inner=[0.3, 0.2, 0.2]), physics={}, seed=3, mesh=False,
                n_dropped=0, settle_steps=360, settled=True, keep=[0, 1, 2, 3, 4, 5, 6, 7, 8, 9], poses=[
        [0.9752679390254556, -0.09646733673595959, -0.19886301831187989, -0.006842005013201261,
         0.0816830848027897, 0.9933392255144015, -0.08127149999568986, -0.04482851781005839,
         0.20537848175049972, 0.06301774351339576, 0.9766516488678753, 0.0597892460874828],
        [0.8128392737893959, -0.5824705143434206, 0.0045182857411402, -0.052919442328173666,
         0.5824851798053536, 0.812786528526067, -0.009437921045952525, -0.019920401320715934,
         0.001824908943538388, 0.010303347371413722, 0.9999452538715766, 0.01290150253688396],
        [-0.422516262324292, -0.9031273838809506, -0.07642602014929388, 0.000703918281014038,
         0.9038167195446222, -0.413525548530166, -0.11005434196079313, 0.013824572708214942,
         0.06778897803557635, -0.1155748640370198, 0.9909828985707658, 0.041351538538908515],
        [-0.8822487798345335, 0.019652959121257408, 0.470373098378569, -0.015172033687002841,
         0.023110310634604423, 0.9997316787190342, 0.0015761053245628316, 0.0026252224941944163,
         -0.4702159121327657, 0.012260985417176346, -0.8824662397019791, 0.06890743925607494],
        [0.30358793496360365, -0.9528034245002036, 2.2846874753437924e-06, 0.11021208971475882,
         -0.9528034245029213, -0.3035879349632312, 5.164443317011121e-07, -0.007463069851478264,
         2.0153362486744167e-07, -2.3336443186112978e-06, -0.9999999999972566, 0.012990009639759976],
        [-0.09586516550410246, 0.9835681780621464, -0.1529820549815608, -0.029927702878751215,
         -0.9496196817001278, -0.13644070029361008, -0.28214605336799825, -0.009085542481091146,
         -0.29838285837262674, 0.11822679225496872, 0.9470956104968926, 0.09666059002681233],
        [0.85509343402535, -0.28930281922750645, -0.43025468954300883, -0.048125154844827864,
         0.4511354563515132, 0.8241434271903295, 0.34243891636537155, 0.04603521603359287,
         0.2555230304869722, -0.48692041465314917, 0.8352343926615805, 0.0704324411601446],
        [0.8907622443690159, 0.450266436382992, -0.06166652474101751, -0.04652099328437736,
         -0.4470227063381884, 0.8436001112262513, -0.2975055501282927, -0.04663678706966765,
         -0.0819348767299692, 0.2925730483247173, 0.9527264493910239, 0.11249341845313279],
        [-0.1714957537224768, -0.09965001477026024, 0.9801321752760933, 0.11744656755861228,
         -0.9560084824071431, -0.22349234721796782, -0.1899972428762966, -0.009325171567388641,
         0.23798526849523846, -0.9695983938163729, -0.05693827085501504, 0.07941306199869662],
        [0.20797889795177057, 0.978127808747857, 0.003281426653709474, -0.09848179163742975,
         0.9274644093498546, -0.19826988568867376, 0.3170154914484874, 0.010508806458497555,
         0.3107322760771606, -0.06288912611188782, -0.9484146827315524, 0.09857342906346153],
    ]),
}
