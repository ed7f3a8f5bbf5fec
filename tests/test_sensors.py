"""Sensor effects measured on real ray-cast frames against their models; presets end to end."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage
from conftest import tiny_config
from test_generate import check_points_on_parts

from binsim import camera as cam
from binsim import pinhole, presets, sensors
from binsim.cli import main
from binsim.generate import make_scene, make_setup
from binsim.objects import load_object

W, H, F = 160, 128, 200.0


def _camera():
    """Camera frame = world frame: geometry below is placed in camera coordinates (z forward)."""
    K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1.0]])
    return cam.Camera(K, W, H, np.eye(4))


def _plane(depth, tilt_deg=0.0):
    """A large plate facing the camera at ``depth``, turned by ``tilt_deg`` about the camera's y axis."""
    plate = trimesh.creation.box(extents=(20, 20, 0.01))
    plate.apply_translation((0, 0, 0.005))  # front face through the origin
    plate.apply_transform(trimesh.transformations.rotation_matrix(np.radians(tilt_deg), (0, 1, 0)))
    plate.apply_translation((0, 0, depth))
    return plate


def _render(static=(), parts=()):
    T = np.stack([np.eye(4)] * len(parts)) if parts else np.zeros((0, 4, 4))
    return cam.render(_camera(), list(parts), T, static=list(static))


def _preset(effects, **geometry):
    return presets.resolve({"name": "test", "geometry": geometry, "effects": effects})


def _z_error_ratio(preset, frame, expected_sigma_z, seed=0):
    """Standard deviation of (noisy - clean) Z-depth in units of the expected sigma, over valid pixels."""
    noisy = sensors.apply(preset, frame, _camera(), np.random.default_rng(seed))
    ok = (frame.depth > 0) & (noisy.depth > 0)
    return np.std((noisy.depth - frame.depth)[ok] / expected_sigma_z[ok])


@pytest.mark.parametrize("depth", [0.8, 1.5, 2.5])
def test_axial_noise_models_match_their_formulas_over_a_floor(depth):
    frame = _render([_plane(depth)])
    assert np.allclose(frame.depth, depth, atol=1e-5)
    ones = np.ones_like(frame.depth)
    # Kinect v1 (Nguyen et al.): every ray is within 60 degrees of the floor normal.
    nguyen = (0.0012 + 0.0019 * (depth - 0.4) ** 2) * ones
    assert abs(_z_error_ratio(_preset({"nguyen_noise": {}}), frame, nguyen) - 1) < 0.1
    # Triangulation: z^2 sigma_d / (f b).
    disparity = depth ** 2 * 0.1 / (580 * 0.075) * ones
    preset = _preset({"disparity_noise": {"sigma_px": 0.1}}, focal_px=580, projector=[0.075, 0, 0])
    assert abs(_z_error_ratio(preset, frame, disparity) - 1) < 0.1
    # Time of flight: sigma * r / sqrt(reflectance cos(theta) / 0.5) along the ray; on the floor cos = 1 / |d|.
    norm = pinhole.ray_norms(_camera())
    tof = 0.002 * depth / np.sqrt(0.5 / norm / 0.5)
    assert abs(_z_error_ratio(_preset({"tof_noise": {"sigma": 0.002}}), frame, tof) - 1) < 0.1


def test_nguyen_noise_grows_beyond_60_degrees_as_in_the_paper():
    frame = _render([_plane(1.2, tilt_deg=70)])
    theta = sensors.incidence(frame.normals, _camera())
    # The plate's incidence is known: the angle between each ray and the plate normal.
    n = np.array([-np.sin(np.radians(70)), 0, -np.cos(np.radians(70))])
    d = cam.pixel_rays(_camera())[..., 3:]
    expected_theta = np.arccos(np.abs(d @ n) / np.linalg.norm(d, axis=-1))
    valid = frame.depth > 0  # the leftmost rays run past the plate
    assert valid.mean() > 0.8 and np.allclose(theta[valid], expected_theta[valid], atol=1e-3)
    z = np.where(valid, frame.depth, 1.0)
    expected = np.where(theta > np.radians(60), 0.0012 + 0.0019 * (z - 0.4) ** 2
                        + 0.0001 / np.sqrt(z) * theta ** 2 / (np.pi / 2 - theta) ** 2, 0.0012 + 0.0019 * (z - 0.4) ** 2)
    assert (theta[valid] > np.radians(60)).mean() > 0.5
    assert abs(_z_error_ratio(_preset({"nguyen_noise": {}}), frame, expected) - 1) < 0.1


def test_lateral_jitter_moves_the_sample_by_the_model_sigma():
    tilt = 45.0
    frame = _render([_plane(1.0, tilt_deg=tilt)])
    theta = sensors.incidence(frame.normals, _camera())
    # Device pixels twice the size of the image's: the image jitter is twice the model's.
    preset = _preset({"lateral_jitter": {}}, focal_px=F / 2)
    out = sensors.apply(preset, frame, _camera(), np.random.default_rng(3))
    # Where on the plate n.X = c did each pixel's jittered ray land? Its u follows from the depth.
    n = np.array([-np.sin(np.radians(tilt)), 0, -np.cos(np.radians(tilt))])
    c = n @ np.array([0, 0, 1.0])
    u = np.arange(W)[None, :]
    du = (W - 1) / 2 + F * (c / out.depth - n[2]) / n[0] - u
    expected = 2 * sensors.sigma_lateral(theta, 0.8, 0.035)
    ratio = du / expected
    assert abs(np.std(ratio) - 1) < 0.1 and abs(np.mean(ratio)) < 0.05
    # The point stays on its pixel's ray: lateral error z * du / f.
    assert np.allclose(sensors.organized_points(out.depth, _camera())[..., :2] / out.depth[..., None],
                       cam.pixel_rays(_camera())[..., 3:5], atol=1e-6)


@pytest.mark.parametrize("baseline", [0.1, 0.2])
def test_projector_shadow_band_behind_a_box_has_the_baseline_width(baseline):
    D, h = 1.0, 0.15
    box = trimesh.creation.box(extents=(0.2, 0.2, h))
    box.apply_translation((0, 0, D - h / 2))
    floor = _plane(D)
    frame = _render([box], parts=[floor])
    preset = _preset({"projector_shadow": {}}, projector=[baseline, 0, 0])
    out = sensors.apply(preset, frame, _camera(), np.random.default_rng(0))
    shadow = (frame.depth > 0) & (out.depth == 0)
    row = shadow[H // 2]
    # The band: floor pixels left of the box (away from the projector at +x), one run.
    cols = np.flatnonzero(row)
    assert len(cols) and np.all(np.diff(cols) == 1) and cols.max() < W / 2
    predicted = F * baseline * h / (D * (D - h))  # the disparity jump between box top and floor
    assert abs(len(cols) - predicted) <= 1.0, (len(cols), predicted)
    # A shadowed pixel is not visible: the floor part loses exactly those pixels.
    assert out.px_visib[0] == frame.px_visib[0] - shadow.sum()
    assert np.all(out.instance[shadow] == cam.BACKGROUND)


def test_disparity_quantisation_steps_have_the_predicted_size():
    frame = _render([_plane(1.0, tilt_deg=20)])
    f, b, step = 580.0, 0.075, 0.125
    q = sensors.disparity_quantisation(frame.depth, f, b, step)
    levels = np.unique(q[q > 0]).astype(np.float64)
    assert len(levels) > 20
    disparity = f * b / levels / step
    assert np.allclose(disparity, np.rint(disparity), atol=2e-3)
    gaps = np.diff(levels)
    predicted = levels[:-1] ** 2 * step / (f * b)  # z^2 dd / (f b), to first order
    assert np.allclose(gaps, predicted, rtol=0.02)
    assert np.abs(q - frame.depth).max() <= 0.5 * (frame.depth.max() ** 2 * step / (f * b)) * 1.01


def test_dropout_rises_with_incidence_and_darkness():
    preset = _preset({"dropout": {"threshold": 0.1, "softness": 0.03}})
    rates = []
    for tilt in (0, 40, 65, 85):
        frame = _render([_plane(1.2, tilt_deg=tilt)])
        valid = frame.depth > 0
        theta = sensors.incidence(frame.normals, _camera())
        expected = sensors.dropout_probability(theta, 0.5, 0.0, 0.1, 0.03, 0.0)[valid].mean()
        out = sensors.apply(preset, frame, _camera(), np.random.default_rng(tilt))
        rate = (out.depth[valid] == 0).mean()
        assert abs(rate - expected) < 4 * np.sqrt(expected * (1 - expected) / valid.sum()) + 1e-3
        rates.append(rate)
    assert rates == sorted(rates) and rates[0] < 0.01 and rates[-1] > 0.3
    frame = _render([_plane(1.2, tilt_deg=65)])
    dark, bright = (sensors.apply(preset, frame, _camera(), np.random.default_rng(1), reflectance=[r])
                    for r in (0.25, 0.9))
    shiny = sensors.apply(preset, frame, _camera(), np.random.default_rng(1), reflectance=[0.9], specular=[0.8])
    assert (dark.depth == 0).mean() > (bright.depth == 0).mean() + 0.3
    assert (shiny.depth == 0).mean() > (bright.depth == 0).mean() + 0.3


def test_mixed_pixels_only_at_depth_discontinuities():
    box = trimesh.creation.box(extents=(0.2, 0.2, 0.1))
    box.apply_translation((0, 0, 0.95))
    frame = _render([_plane(1.0)], parts=[box])
    near = ndimage.minimum_filter(frame.depth, size=3, mode="nearest")
    far = ndimage.maximum_filter(frame.depth, size=3, mode="nearest")
    edge = far - near > 0.01
    out = sensors.apply(_preset({"mixed_pixels": {"jump": 0.01, "fraction": 1.0}}), frame, _camera(),
                        np.random.default_rng(0))
    changed = out.depth != frame.depth
    assert changed.sum() > 100 and np.array_equal(changed, edge)
    assert np.all((out.depth[changed] >= near[changed]) & (out.depth[changed] <= far[changed]))
    assert np.all(out.instance[changed] == cam.BACKGROUND)  # on no surface
    half = sensors.apply(_preset({"mixed_pixels": {"fraction": 0.5}}), frame, _camera(), np.random.default_rng(0))
    assert abs((half.depth != frame.depth)[edge].mean() - 0.5) < 0.1


def test_outliers_are_the_given_fraction_and_lie_in_the_working_range():
    frame = _render(parts=[_plane(1.0)])
    preset = _preset({"outliers": {"fraction": 0.01}}, range=[0.5, 2.0])
    out = sensors.apply(preset, frame, _camera(), np.random.default_rng(0))
    stray = out.instance == cam.BACKGROUND
    assert abs(stray.mean() - 0.01) < 4 * np.sqrt(0.01 * 0.99 / stray.size)
    assert np.all((out.depth[stray] >= 0.5) & (out.depth[stray] <= 2.0))
    assert np.array_equal(out.depth[~stray], frame.depth[~stray])
    assert out.px_visib[0] == (~stray).sum()


def test_storage_quantisation_steps_of_a_tenth_of_a_millimetre():
    frame = _render([_plane(1.0, tilt_deg=30)])
    out = sensors.apply(_preset({"storage_quantisation": {"step": 0.0001}}), frame, _camera(),
                        np.random.default_rng(0))
    units = out.depth.astype(np.float64) / 1e-4
    assert np.allclose(units, np.rint(units), atol=1e-3)
    assert np.abs(out.depth - frame.depth).max() <= 0.5e-4 + 1e-6
    assert len(np.unique(units)) > 100
    assert sensors.storage_quantisation(np.array([6.5, 6.6], np.float32), 1e-4).tolist() == [np.float32(6.5), 0.0]


def test_ideal_points_are_exactly_on_the_surfaces():
    model = load_object("conrod", n_points=256)
    scene, _ = make_scene(make_setup(tiny_config("sensor=ideal", count=(6, 6)), [model]), 0)
    assert np.array_equal(scene.depth, scene.depth_clean)
    labels = scene.instance.ravel()[scene.pixel]
    # Every unoccluded pixel of a part is visible (the pile's parts hide one another: px_all counts alone).
    assert np.array_equal(np.bincount(labels[labels >= 0], minlength=len(scene.px_all)), scene.px_visib)
    for k in range(len(scene.gt_object)):
        T_object_camera = np.linalg.inv(scene.gt_T_camera_object[k])
        pts = scene.points[labels == k] @ T_object_camera[:3, :3].T + T_object_camera[:3, 3]
        # trimesh's exact closest points: Open3D's float32 distance query is off by up to ~50 um here
        assert trimesh.proximity.closest_point(model.mesh, pts)[1].max() < 1e-6


@pytest.fixture(scope="module")
def conrod():
    return load_object("conrod", n_points=256)


@pytest.mark.parametrize("name", presets.builtin_names())
def test_every_preset_keeps_the_ground_truth_and_is_deterministic(name, conrod):
    setup = make_setup(tiny_config(f"sensor={name}", count=(6, 6)), [conrod])
    scene, _ = make_scene(setup, 0)
    assert scene.attrs["sensor"] == name and setup.config["sensor"]["name"] == name
    check_points_on_parts(scene, conrod, setup.config["sensor"])
    # Annotations count what the sensor returned inside each part's clean silhouette.
    labels = scene.instance.ravel()[scene.pixel]
    ideal, _ = make_scene(make_setup(tiny_config("sensor=ideal", count=(6, 6)), [conrod]), 0)  # the same pile
    inside = (labels >= 0) & (labels == ideal.instance.ravel()[scene.pixel])
    assert np.array_equal(np.bincount(labels[inside], minlength=len(scene.px_visib)), scene.px_visib)
    assert np.all(scene.depth[scene.instance >= 0] > 0)
    again, _ = make_scene(setup, 0)
    assert np.array_equal(scene.depth, again.depth) and np.array_equal(scene.instance, again.instance)
    if name != "ideal":
        assert not np.array_equal(scene.depth, scene.depth_clean)


@pytest.mark.parametrize("name", presets.builtin_names())
def test_every_labelled_point_lies_on_its_part_also_at_silhouettes(name):
    # Thin gears in a pile: many silhouette pixels at grazing incidence, where kinect-v1's noise
    # models put labelled returns up to 234 mm off their part before binsim.sensors.off_surface.
    gear = load_object("large_gear", n_points=256)
    setup = make_setup(tiny_config(f"sensor={name}", count=(5, 5)), [gear])
    for index in range(2):
        check_points_on_parts(make_scene(setup, index)[0], gear, setup.config["sensor"])


def test_the_preset_is_stored_resolved_and_overridable():
    cfg = tiny_config("sensor=kinect-v1", "sensor.effects.nguyen_noise=false", "sensor.geometry.projector=[0.1, 0, 0]")
    s = cfg["sensor"]
    assert "nguyen_noise" not in s["effects"] and s["geometry"]["projector"] == [0.1, 0.0, 0.0]
    assert s["effects"]["dropout"]["rate"] == 0.0 and s["sources"]  # every parameter and the source
    assert presets.resolve(s) == s  # a dataset's stored config resolves to itself


def test_sensors_lists_every_preset(capsys):
    assert main(["sensors"]) == 0
    out = capsys.readouterr().out
    for name in presets.builtin_names():
        assert name in out
    assert "Nguyen" in out


@pytest.mark.parametrize("argv, words", [
    (["--sensor", "kinect"], "did you mean 'kinect-v1'"),
    (["--set", "sensor.effects.dropout.rate=1.5"], "'sensor.effects.dropout.rate' = 1.5: must be a fraction in [0, 1)"),
    (["--set", "sensor.effects.dropuot={}"], "did you mean 'sensor.effects.dropout'"),
    (["--sensor", "kinect-v1", "--set", "sensor.geometry.projector=null"],
     "'sensor.geometry.projector' = None: must be set (the effect 'projector_shadow' needs it)"),
    (["--sensor", "missing.yaml"], "not found"),
])
def test_bad_sensor_input_is_one_line_and_exit_2(argv, words, capsys):
    assert main(["generate", "--object", "conrod", "--scenes", "1", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("binsim: error:") and words in err and "\n" not in err
