"""Seeded sensor effects on a clean ray-cast frame, composed by a preset (see docs/sensors.md)."""

from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import open3d as o3d
from scipy import ndimage
from scipy.special import expit

from .camera import BACKGROUND, CAST_THREADS, cast
from .pinhole import pixel_rays, ray_norms
from .schema import Number

# Incidence angles are clipped below 90 degrees, where the grazing-angle terms diverge.
MAX_INCIDENCE = np.radians(89.0)
# Reflectance of the reference surface of the time-of-flight noise model.
TOF_REFLECTANCE = 0.5
UINT16_MAX = 65535


def organized_points(depth, camera):
    """Camera-frame point of every pixel (zeros where depth is 0).

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres.
    camera : Camera

    Returns
    -------
    (H, W, 3) float32
    """
    return pixel_rays(camera)[..., 3:] * depth[..., None]


def incidence(normals, camera):
    """Angle between each pixel's ray and the surface normal there.

    Parameters
    ----------
    normals : (H, W, 3) float32
        Unit normals, camera frame; zeros where no surface.
    camera : Camera

    Returns
    -------
    (H, W) float32
        Radians in [0, ``MAX_INCIDENCE``]; the maximum where no surface.
    """
    d = pixel_rays(camera)[..., 3:]
    cos = np.abs(np.einsum("...i,...i->...", normals, d)) / ray_norms(camera)
    return np.minimum(np.arccos(np.clip(cos, 0.0, 1.0)), MAX_INCIDENCE).astype(np.float32)


def sigma_nguyen(depth, theta):
    """Kinect v1 axial noise of Nguyen, Izadi & Lovell (2012), eq. 6.

    sigma_z = 0.0012 + 0.0019 (z - 0.4)^2 m up to 60 degrees incidence, plus
    0.0001 / sqrt(z) * theta^2 / (pi/2 - theta)^2 beyond.

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres (> 0 where it matters).
    theta : (H, W) float32
        Incidence angle, radians.

    Returns
    -------
    (H, W) array
        Standard deviation of the Z-depth, metres, of the dtype of ``depth``.
    """
    z = np.maximum(depth, 1e-3)
    sigma = 0.0012 + 0.0019 * (z - 0.4) ** 2
    grazing = 0.0001 / np.sqrt(z) * theta ** 2 / (np.pi / 2 - theta) ** 2
    return np.where(theta > np.radians(60.0), sigma + grazing, sigma)


def sigma_disparity(depth, focal_px, baseline, sigma_px):
    """Triangulation noise: a disparity error of ``sigma_px`` is a depth error z^2 sigma_px / (f b).

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres.
    focal_px : float
        The device's focal length, its own pixels.
    baseline : float
        Camera-projector (or stereo) distance, metres.
    sigma_px : float
        Standard deviation of the disparity, device pixels.

    Returns
    -------
    (H, W) array
        Standard deviation of the Z-depth, metres, of the dtype of ``depth``.
    """
    return depth ** 2 * (sigma_px / (focal_px * baseline))


def sigma_tof(depth, ray_norm, theta, reflectance, sigma):
    """Shot-noise-limited time-of-flight noise: the range error grows as r / sqrt(reflectance cos theta).

    The returned amplitude falls as reflectance * cos(theta) / r^2 and the phase
    noise as one over its square root (Lange & Seitz 2001), so
    sigma_r = sigma * (r / 1 m) * sqrt(0.5 / (reflectance cos theta)).

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres.
    ray_norm : (H, W) float32
        See :func:`binsim.pinhole.ray_norms`.
    theta : (H, W) float32
        Incidence angle, radians.
    reflectance : (H, W) float32
        Diffuse reflectance of the surface hit, 0..1.
    sigma : float
        Range noise at 1 m on a surface of reflectance 0.5 facing the camera, metres.

    Returns
    -------
    (H, W) array
        Standard deviation of the range along the ray, metres, of the dtype of ``depth``.
    """
    signal = np.maximum(reflectance * np.cos(theta), 1e-2) / TOF_REFLECTANCE
    return sigma * depth * ray_norm / np.sqrt(signal)


def sigma_lateral(theta, sigma_px, angle_gain):
    """Lateral noise of Nguyen, Izadi & Lovell (2012): sigma_L = sigma_px + angle_gain theta / (pi/2 - theta).

    Parameters
    ----------
    theta : (H, W) float32
        Incidence angle, radians.
    sigma_px, angle_gain : float
        0.8 and 0.035 device pixels for the Kinect v1.

    Returns
    -------
    (H, W) float32
        Standard deviation of the pixel offset per image axis, device pixels.
    """
    return (sigma_px + angle_gain * theta / (np.pi / 2 - theta)).astype(np.float32)


def lateral_jitter(camera, raycaster, n_parts, sigma, rng):
    """Cast each pixel's ray through a randomly offset sub-pixel position.

    The sensor reports at pixel (u, v) what it saw at (u + du, v + dv); the point
    stays on the pixel's own ray, so it moves sideways by du z / fx.

    Parameters
    ----------
    camera : Camera
    raycaster : open3d.t.geometry.RaycastingScene
        :attr:`Frame.raycaster`.
    n_parts : int
    sigma : (H, W) float32
        Standard deviation of du and dv, image pixels.
    rng : numpy.random.Generator

    Returns
    -------
    depth : (H, W) float32
    instance : (H, W) int16
    normals : (H, W, 3) float32
        What each pixel sees, as :func:`binsim.camera.cast` returns it.
    surface : (H, W, 3) float32
        The surface points the offset rays hit (camera frame; ray origin where nothing is hit):
        what the projector must light. The reported point, on the pixel's own ray, lies off a
        tilted surface by about du z / fx tan(tilt).
    """
    offset = rng.standard_normal((camera.height, camera.width, 2), dtype=np.float32) * sigma[..., None]
    rays = pixel_rays(camera).copy()
    rays[..., 3] += offset[..., 0] / np.float32(camera.K[0, 0])
    rays[..., 4] += offset[..., 1] / np.float32(camera.K[1, 1])
    depth, instance, normals = cast(raycaster, rays, n_parts)
    return depth, instance, normals, rays[..., 3:] * depth[..., None]


def projector_shadow(points, normals, valid, raycaster, projector, tolerance):
    """Returns whose surface point the projector does not light.

    A point is lit if the first hit of the ray from the projector centre towards
    it is the point itself (within ``tolerance``) and its surface faces the projector.
    Only the centre matters: the projector's field of view is taken to cover the image.

    Parameters
    ----------
    points : (H, W, 3) float32
        Camera-frame hit points.
    normals : (H, W, 3) float32
        Unit normals there, turned towards the camera.
    valid : (H, W) bool
        Pixels with a surface.
    raycaster : open3d.t.geometry.RaycastingScene
        The camera-frame scene.
    projector : (3,) float
        Projector centre, camera frame, metres.
    tolerance : float
        Metres.

    Returns
    -------
    (H, W) bool
        True where the pixel returns nothing.
    """
    o = np.asarray(projector, dtype=np.float32)
    rays = np.empty(points.shape[:-1] + (6,), dtype=np.float32)
    rays[..., :3] = o
    to_point = np.subtract(points, o, out=rays[..., 3:])
    facing_away = np.einsum("...i,...i->...", normals, to_point) >= 0
    # Shortened by the tolerance, so that any hit before ray parameter 1 blocks the light
    # (an any-hit occlusion query is cheaper than a first-hit cast).
    to_point *= (1.0 - tolerance / np.maximum(np.linalg.norm(to_point, axis=-1), tolerance * 2))[..., None]
    blocked = raycaster.test_occlusions(o3d.core.Tensor(rays), tfar=1.0, nthreads=CAST_THREADS).numpy().astype(bool)
    return valid & (blocked | facing_away)


def mixed_pixels(depth, jump, fraction, rng):
    """Pixels straddling a depth discontinuity return a depth between the two surfaces.

    A pixel whose 3 x 3 neighbourhood spans more than ``jump`` is mixed with
    probability ``fraction``; its depth becomes near + w (far - near), w uniform
    in [0, 1) (the share of its footprint on the far surface). Neighbours without
    a return do not mix.

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres, 0 = no return.
    jump : float
        Metres.
    fraction : float
        In [0, 1].
    rng : numpy.random.Generator

    Returns
    -------
    depth : (H, W) float32
    mixed : (H, W) bool
    """
    valid = depth > 0
    near = ndimage.minimum_filter(np.where(valid, depth, np.inf), size=3, mode="nearest")
    far = ndimage.maximum_filter(np.where(valid, depth, 0), size=3, mode="nearest")
    edge = np.flatnonzero(valid & (far - near > jump))
    u = rng.random((2, len(edge)), dtype=np.float32)
    pick = edge[u[0] < fraction]
    out = depth.copy()
    out.flat[pick] = near.flat[pick] + u[1][u[0] < fraction] * (far.flat[pick] - near.flat[pick])
    mixed = np.zeros(depth.shape, dtype=bool)
    mixed.flat[pick] = True
    return out, mixed


def axial_noise(depth, sigma, ray_norm, rng):
    """Gaussian noise of the range along each pixel's ray (the point slides along its ray).

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres, 0 = no return (kept).
    sigma : (H, W) float32 or float32
        Standard deviation of the range, metres (of the Z-depth times ``ray_norm``).
    ray_norm : (H, W) float32
        See :func:`binsim.pinhole.ray_norms`.
    rng : numpy.random.Generator

    Returns
    -------
    (H, W) float32
    """
    noise = rng.standard_normal(depth.shape, dtype=np.float32) * sigma
    # A range error r moves the Z-depth by r / |d| (d has z = 1).
    return np.where(depth > 0, depth + noise / ray_norm, 0.0).astype(np.float32)


def disparity_quantisation(depth, focal_px, baseline, step_px):
    """Round the disparity f b / z to multiples of ``step_px``: depth steps of z^2 step / (f b).

    Parameters
    ----------
    depth : (H, W) float32
        Z-depth, metres, 0 = no return.
    focal_px, baseline : float
        Device focal length (px) and baseline (m).
    step_px : float
        Disparity resolution, device pixels.

    Returns
    -------
    (H, W) float32
        0 where the rounded disparity is 0 (beyond the device's reach).
    """
    fb = focal_px * baseline
    d = np.rint(fb / np.where(depth > 0, depth, np.inf) / step_px) * step_px
    return np.where(d > 0, fb / np.maximum(d, step_px), 0.0).astype(np.float32)


def dropout_probability(theta, reflectance, specular, threshold, softness, rate):
    """Chance that a return is lost, from the diffuse signal reflectance (1 - specular) cos theta.

    p = rate + (1 - rate) / (1 + exp((signal - threshold) / softness)): half the
    returns are lost where the signal is ``threshold``; grazing, dark and shiny
    surfaces lose most.

    Parameters
    ----------
    theta : (H, W) float32
        Incidence angle, radians.
    reflectance, specular : (H, W) float32
        Of the surface hit, 0..1.
    threshold, softness : float
        Signal level of 50 % loss and the width of the transition.
    rate : float
        Loss everywhere, independent of the signal.

    Returns
    -------
    (H, W) float32
    """
    signal = reflectance * (1.0 - specular) * np.cos(theta)
    return (rate + (1.0 - rate) * expit((threshold - signal) / softness)).astype(np.float32)


def outliers(depth, fraction, low, high, rng):
    """A random return, uniform in [low, high), at a random ``fraction`` of all pixels.

    Returns
    -------
    depth : (H, W) float32
    stray : (H, W) bool
        The outlier pixels.
    """
    stray = rng.random(depth.shape, dtype=np.float32) < fraction
    out = depth.copy()
    out[stray] = rng.uniform(low, high, int(stray.sum()))
    return out, stray


def storage_quantisation(depth, step):
    """Round depths to multiples of ``step`` as a uint16 image stores them (BOP: 0.1 mm).

    Depths beyond 65535 steps cannot be stored and become 0.

    Parameters
    ----------
    depth : (H, W) float32
        Metres.
    step : float
        Metres.

    Returns
    -------
    (H, W) float32
    """
    q = np.rint(depth.astype(np.float64) / step)
    return np.where(q <= UINT16_MAX, q * step, 0.0).astype(np.float32)


def baseline(geometry):
    """Camera-to-projector distance of a preset's ``geometry``, metres (the triangulation baseline)."""
    return sum(v * v for v in geometry["projector"]) ** 0.5


@dataclass
class Shot:
    """A clean frame on its way through a preset's effects: what each effect reads and updates.

    Attributes
    ----------
    frame : Frame
        The clean frame.
    camera : Camera
    geometry : dict
        The preset's (``focal_px``, ``projector``, ``range``).
    rng : numpy.random.Generator
    reflectance, specular : (K + 1,) float32
        Per part, and last for the bin/background.
    depth : (H, W) float32
        Metres, 0 = no return.
    instance : (H, W) int16
    normals : (H, W, 3) float32
    lost : (H, W) bool
        Pixels that return nothing.
    stray : (H, W) bool
        Returns that lie on no surface (mixed pixels, outliers).
    surface : (H, W, 3) float32 or None
        The surface points sampled, camera frame, when they are not the reported ones
        (lateral jitter); None: ``depth`` back-projected along each pixel's ray.
    """

    frame: object
    camera: object
    geometry: dict
    rng: np.random.Generator
    reflectance: np.ndarray
    specular: np.ndarray
    depth: np.ndarray
    instance: np.ndarray
    normals: np.ndarray
    lost: np.ndarray
    stray: np.ndarray
    surface: np.ndarray = None
    _theta: tuple = field(default=(None, None), repr=False)

    @property
    def theta(self):
        """(H, W) float32 incidence angles of the current normals (computed once per set of normals)."""
        if self._theta[0] is not self.normals:  # the arccos over the image costs: only for effects that ask
            self._theta = (self.normals, incidence(self.normals, self.camera))
        return self._theta[1]

    @property
    def ray_norm(self):
        """(H, W) float32, see :func:`binsim.pinhole.ray_norms`."""
        return ray_norms(self.camera)

    @property
    def baseline(self):
        """See :func:`baseline`."""
        return baseline(self.geometry)


# When effects run, in this order (see Effect.stage).
STAGES = ("sample", "noise", "measure", "return")


@dataclass(frozen=True)
class Effect:
    """One sensor effect as plain data: its parameters, what it needs, what it does and its share of the noise.

    Attributes
    ----------
    name : str
        Its key under a preset's ``effects``.
    stage : {"sample", "noise", "measure", "return"}
        When :func:`apply` runs it: on the geometry of the sample; as an axial noise model
        (the models' range deviations add in variance to one draw); on the measurement,
        before the working range cuts it; on the returns after that.
    run : callable
        ``run(shot, params)`` updates the :class:`Shot` in place; in the ``noise`` stage it
        returns the standard deviation of the range instead, (H, W) or scalar float32, metres.
    params : dict
        Parameter -> ``(default, binsim.schema.Number)``.
    needs : tuple of str
        Geometry fields it cannot do without.
    normals : bool
        Whether it reads the clean frame's surface normals.
    variance : callable or None
        ``variance(z, params, geometry, reflectance)``: its Z-depth variance on the optical
        axis, surface facing the camera (:func:`depth_sigma`); None if it depends on the
        shape around the point.
    """

    name: str
    stage: str
    run: Callable
    params: dict = field(default_factory=dict)
    needs: tuple = ()
    normals: bool = False
    variance: Callable | None = None


def _lateral_jitter(s, p):
    scale = s.camera.K[0, 0] / s.geometry["focal_px"]  # device pixels -> image pixels
    sigma = sigma_lateral(s.theta, **p) * np.float32(scale)
    s.depth, s.instance, s.normals, s.surface = lateral_jitter(s.camera, s.frame.raycaster, len(s.frame.px_all),
                                                               sigma, s.rng)
    s.lost = s.depth <= 0


def _projector_shadow(s, p):
    # The projector lights the surface point sampled, which lateral jitter moves off the pixel's own ray.
    surface = organized_points(s.depth, s.camera) if s.surface is None else s.surface
    s.lost |= projector_shadow(surface, s.normals, ~s.lost, s.frame.raycaster, s.geometry["projector"],
                               p["tolerance"])
    s.depth = np.where(s.lost, 0.0, s.depth).astype(np.float32)


def _mixed_pixels(s, p):
    s.depth, mixed = mixed_pixels(s.depth, p["jump"], p["fraction"], s.rng)
    s.stray |= mixed


def _disparity_quantisation(s, p):
    s.depth = disparity_quantisation(s.depth, s.geometry["focal_px"], s.baseline, p["step_px"])


def _dropout(s, p):
    chance = dropout_probability(s.theta, s.reflectance[s.instance], s.specular[s.instance], **p)
    s.lost |= s.rng.random(s.depth.shape, dtype=np.float32) < chance


def _outliers(s, p):
    valid = s.frame.depth[s.frame.depth > 0]
    low, high = s.geometry["range"] or ((valid.min(), valid.max()) if len(valid) else (0.0, 1.0))
    s.depth, extra = outliers(s.depth, p["fraction"], low, high, s.rng)
    s.lost &= ~extra
    s.stray |= extra


def _storage_quantisation(s, p):
    s.depth = storage_quantisation(s.depth, p["step"])
    s.lost |= s.depth <= 0


def _disparity_variance(z, step_px, geometry):
    # One disparity step is a depth step of z^2 step / (f b).
    return sigma_disparity(z, geometry["focal_px"], baseline(geometry), step_px) ** 2


_SIGMA_M = Number(min=0, noun="a standard deviation", unit="m")
_SIGMA_PX = Number(min=0, noun="a standard deviation", unit="device pixels")
_FRACTION = Number(min=0, max=1, max_open=True, noun="a fraction")

# Every effect a preset can name, in the order of application (stage by stage).
EFFECTS = {fx.name: fx for fx in (
    Effect("lateral_jitter", "sample", _lateral_jitter, needs=("focal_px",), normals=True, params={
        "sigma_px": (0.8, _SIGMA_PX), "angle_gain": (0.035, Number(min=0, unit="device pixels"))}),
    Effect("projector_shadow", "sample", _projector_shadow, needs=("projector",), normals=True, params={
        "tolerance": (0.0005, Number(min=0, min_open=True, noun="a length", unit="m"))}),
    Effect("mixed_pixels", "sample", _mixed_pixels, params={
        "jump": (0.01, Number(min=0, min_open=True, noun="a depth step", unit="m")),
        "fraction": (1.0, Number(min=0, max=1, noun="a fraction"))}),
    Effect("nguyen_noise", "noise", lambda s, p: sigma_nguyen(s.depth, s.theta) * s.ray_norm, normals=True,
           variance=lambda z, p, g, r: sigma_nguyen(z, 0.0) ** 2),
    Effect("disparity_noise", "noise",
           lambda s, p: sigma_disparity(s.depth, s.geometry["focal_px"], s.baseline, p["sigma_px"]) * s.ray_norm,
           needs=("focal_px", "projector"), params={"sigma_px": (0.08, _SIGMA_PX)},
           variance=lambda z, p, g, r: _disparity_variance(z, p["sigma_px"], g)),
    Effect("range_noise", "noise", lambda s, p: np.float32(p["sigma"]), params={"sigma": (0.0003, _SIGMA_M)},
           variance=lambda z, p, g, r: p["sigma"] ** 2),
    Effect("tof_noise", "noise",
           lambda s, p: sigma_tof(s.depth, s.ray_norm, s.theta, s.reflectance[s.instance], p["sigma"]),
           normals=True, params={"sigma": (0.0015, _SIGMA_M)},
           variance=lambda z, p, g, r: sigma_tof(z, 1.0, 0.0, r, p["sigma"]) ** 2),
    Effect("disparity_quantisation", "measure", _disparity_quantisation, needs=("focal_px", "projector"),
           params={"step_px": (0.125, Number(min=0, min_open=True, noun="a disparity step", unit="device pixels"))},
           variance=lambda z, p, g, r: _disparity_variance(z, p["step_px"], g) / 12),  # uniform error
    Effect("dropout", "measure", _dropout, normals=True, params={
        "threshold": (0.05, Number(min=0, noun="a signal level")),
        "softness": (0.02, Number(min=0, min_open=True, noun="a signal spread")),
        "rate": (0.0, _FRACTION)}),
    Effect("outliers", "return", _outliers, params={"fraction": (0.001, _FRACTION)}),
    Effect("storage_quantisation", "return", _storage_quantisation,
           params={"step": (0.0001, Number(min=0, min_open=True, noun="a depth step", unit="m"))},
           variance=lambda z, p, g, r: p["step"] ** 2 / 12),  # uniform error
)}


def _active(preset, stage):
    """``(effect, params)`` of the preset's effects in ``stage``, in the order of application."""
    return [(fx, preset["effects"][fx.name]) for fx in EFFECTS.values()
            if fx.stage == stage and fx.name in preset["effects"]]


def depth_sigma(preset, depth, reflectance=TOF_REFLECTANCE):
    """Standard deviation of a preset's Z-depth error on the optical axis, surface facing the camera.

    The effects' variances add (see :attr:`Effect.variance`): the axial noise models, and
    the quantisation steps as uniform errors (step / sqrt(12)). Lateral jitter and mixed
    pixels, which depend on the shape around the point, are not included.

    Parameters
    ----------
    preset : dict
        Resolved by :func:`binsim.presets.resolve`.
    depth : float or array
        Z-depth, metres.
    reflectance : float

    Returns
    -------
    float or array
        Metres.
    """
    z = np.asarray(depth, dtype=np.float64)
    var = np.zeros_like(z)
    for fx in EFFECTS.values():
        if fx.variance is not None and fx.name in preset["effects"]:
            var += fx.variance(z, preset["effects"][fx.name], preset["geometry"], reflectance)
    return np.sqrt(var)


# A labelled return may lie this many normal-incidence standard deviations off the point it sampled.
OFF_SURFACE_SIGMAS = 4.0


def off_surface(preset, camera, depth, sampled, surface, instance, n_parts, reflectance):
    """Part returns reported farther from the surface point they sampled than the sensor's noise, (H, W) bool.

    Near grazing incidence (a part's silhouette) the noise models' spreads, axial and
    lateral, grow without bound: such a return can land tens of mm off its part, on the
    floor's side of the silhouette. It keeps its depth but loses its label, as a mixed
    pixel does, so every labelled point lies within ``OFF_SURFACE_SIGMAS`` standard
    deviations of the noise at normal incidence (:func:`depth_sigma`, and the lateral
    jitter's ``sigma_px``) of its part.

    Parameters
    ----------
    preset : dict
    camera : Camera
    depth, sampled : (H, W) float
        Z-depth measured and as sampled (after the geometric effects), metres.
    surface : (H, W, 3) float or None
        The surface points sampled (lateral jitter), camera frame; None: ``sampled`` on
        each pixel's own ray.
    instance : (H, W) int
        Part index of each sample (>= n_parts or < 0: not a part).
    n_parts : int
    reflectance : (n_parts + 1,) float

    Returns
    -------
    (H, W) bool
    """
    part = (instance >= 0) & (instance < n_parts)
    axial = depth_sigma(preset, sampled, reflectance[np.clip(instance, 0, n_parts)])
    jitter = preset["effects"].get("lateral_jitter")
    if surface is None or not jitter:
        return part & (np.abs(depth - sampled) > OFF_SURFACE_SIGMAS * axial)
    lateral = jitter["sigma_px"] * sampled / preset["geometry"]["focal_px"]  # metres per axis at normal incidence
    reported = organized_points(depth, camera)
    miss = np.linalg.norm(reported - surface, axis=-1)
    return part & (miss > OFF_SURFACE_SIGMAS * np.sqrt(axial ** 2 + 2 * lateral ** 2))


def needs_normals(preset):
    """Whether :func:`apply` reads :attr:`Frame.normals` for this preset (the camera can skip them)."""
    return any(EFFECTS[name].normals for name in preset["effects"])


def apply(preset, frame, camera, rng, reflectance=None, specular=None):
    """What the sensor of ``preset`` returns for a clean frame.

    Effects run in the order of :data:`EFFECTS`, a physical one whatever their order in the
    preset: the geometry of the sample first (lateral jitter, projector shadow, mixed
    pixels), then the measurement (axial noise, disparity quantisation, dropouts and the
    working range, outliers), then storage quantisation.

    Parameters
    ----------
    preset : dict
        Resolved by :func:`binsim.presets.resolve`.
    frame : Frame
        Clean frame from :func:`binsim.camera.render`.
    camera : Camera
    rng : numpy.random.Generator
    reflectance, specular : (K + 1,) float or None
        Per part, and last for the bin/background, so that ``values[instance]``
        looks up any pixel. Default 0.5 and 0 everywhere.

    Returns
    -------
    Frame
        ``depth`` as returned (0 = nothing), ``instance`` of the returns that lie on a
        part (``BACKGROUND`` where nothing returns, and for mixed pixels, outliers and
        returns reported off their surface, :func:`off_surface`), ``px_visib`` counting
        those returns inside their part's clean silhouette (at most ``px_all``);
        ``px_all``, ``normals`` and ``raycaster`` are the clean frame's.
    """
    n_parts = len(frame.px_all)
    s = Shot(frame, camera, preset["geometry"], rng,
             reflectance=np.full(n_parts + 1, 0.5, np.float32) if reflectance is None
             else np.asarray(reflectance, np.float32),
             specular=np.zeros(n_parts + 1, np.float32) if specular is None else np.asarray(specular, np.float32),
             depth=frame.depth, instance=frame.instance, normals=frame.normals, lost=frame.depth <= 0,
             stray=np.zeros(frame.depth.shape, dtype=bool))
    for fx, p in _active(preset, "sample"):
        fx.run(s, p)
    sampled = s.depth
    sigmas = [fx.run(s, p) for fx, p in _active(preset, "noise")]  # range standard deviations, metres
    if sigmas:
        # Independent models add in variance; sqrt(x * x) == x exactly, so one model passes unchanged
        # (the gaussian preset reproduces binsim's earlier noise bit for bit).
        s.depth = axial_noise(s.depth, np.sqrt(sum(x * x for x in sigmas)), s.ray_norm, rng)
    for fx, p in _active(preset, "measure"):
        fx.run(s, p)
    if s.geometry["range"] is not None:
        s.lost |= (s.depth < s.geometry["range"][0]) | (s.depth > s.geometry["range"][1])
    s.lost |= s.depth <= 0
    for fx, p in _active(preset, "return"):
        fx.run(s, p)
    s.stray |= off_surface(preset, camera, s.depth, sampled, s.surface, s.instance, n_parts, s.reflectance)
    depth = np.where(s.lost, 0.0, s.depth).astype(np.float32)
    instance = np.where(s.lost | s.stray, BACKGROUND, s.instance).astype(np.int16)
    # Visible: returns labelled k inside part k's clean silhouette (BOP's mask_visib within its mask);
    # lateral jitter labels a few returns just outside it, which do not count.
    inside = (instance >= 0) & (instance == frame.instance)
    px_visib = np.bincount(instance[inside].ravel(), minlength=n_parts).astype(np.int32)
    return replace(frame, depth=depth, instance=instance, px_visib=px_visib)
