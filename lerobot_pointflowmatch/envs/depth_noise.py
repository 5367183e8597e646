"""What an active-stereo RealSense D4xx-class camera returns for a scene, made from an exact
metric depth image: depth-dependent error, holes, flying pixels and 1 mm quantization.

:func:`add_depth_noise` takes the exact z-depth the renderer gives (float metres, 0 = no return)
and returns what the camera would: float32 metres on its 1 mm grid, 0 where it returns nothing.
Everything random comes from the ``numpy.random.Generator`` passed in, so one generator state
gives one image. The named levels (:data:`LEVELS`: ``none``, ``low``, ``medium``, ``high``) are
:class:`DepthNoiseModel` instances; :func:`depth_noise_model` looks one up.

The model, in the order it is applied
-------------------------------------
All geometry is that of a D4xx: depth is matched in the LEFT imager's frame (the depth image's),
the right imager sits ``baseline_m`` to its right (+x of the OpenCV camera frame), and depth is
``z = f B / d`` for a disparity ``d`` in pixels.

1. **Depth error, RMS growing with z^2.** Disparity is matched to a subpixel RMS error
   ``subpixel_rms_px``; the disparity error is drawn N(0, subpixel^2) per pixel and mapped
   through ``z = f_s B / d``, so the depth error's RMS is, to first order, Intel's formula
   ``RMS(z) = z^2 * subpixel / (f_s * B)`` (:meth:`DepthNoiseModel.rms_m`). ``f_s`` is the
   focal length in pixels of the stereo matcher's own images, ``0.5 * sensor_width_px /
   tan(sensor_hfov_deg / 2)``: the error in metres is that of the camera running at its native
   resolution, whatever size the image is rendered at (a 128 x 128 render stands for a resized
   848 x 480 stream, not for a camera matching at 128 pixels). Independent per pixel.
2. **Flying pixels.** A pixel next to a depth discontinuity (a 4-neighbour whose depth differs
   more than a surface at ``edge_slope_deg`` to the view ray would: ``|dz| > z tan(edge_slope) /
   f``, ``f`` the image's focal length) becomes, with probability ``flying_prob``, a point on the
   segment between its own depth and the far side's (uniform): the matching window straddles both
   surfaces. Both sides of an edge can fly.
3. **Holes** (0, no return), each independent:

   - the *stereo shadow*: pixels the right imager cannot see, because something nearer to their
     right hides them in its view (a band on the LEFT side of every near object, ``f B (1/z_near
     - 1/z_far)`` pixels wide) or because they are outside its field of view (the *invalid depth
     band* at the left edge of the image, ``f B / z`` pixels wide). Both are exact for the image's
     own focal length ``f`` (``shadow``);
   - *oblique surfaces*: a surface seen at incidence angle theta beyond ``oblique_start_deg``
     (theta between the view ray and the surface normal, from the depth's own gradients) is a hole
     with a probability rising linearly in cos(theta) from 0 there to ``oblique_dropout`` at 90 degrees;
   - *random dropout*: each pixel with probability ``dropout``;
   - *blob holes*: patches about ``blob_size`` of the image width across covering a fraction
     ``blob_dropout`` of the image (a smooth random field thresholded: low texture, specular
     spots, IR-absorbing material);
   - returns nearer than ``min_depth_m`` (the camera's minimum range; they take no part in
     flying pixels, but still cast their stereo shadow).

4. **Quantization** to ``depth_unit_m`` (1 mm: what a uint16 millimetre stream holds); a value
   that rounds to 0 is no return.

Not modelled: the per-unit z-accuracy bias (a calibration error, up to ~2 % on a D435), the
spatial correlation of the error over the matching window (sub-pixel at the sizes this plugin
renders), temporal filtering, the projector's own shadow, and multi-camera IR interference.

Levels
------
Sensor geometry for every level: Intel RealSense D435, baseline 50 mm, depth stream 848 pixels
wide with a 90 degree horizontal field of view (the values of Intel's worked example of the RMS
formula; the datasheet gives 87 +- 3 degrees), so ``f_s = 424`` px and ``RMS = 0.0472 z^2 *
subpixel`` metres; minimum range 0.11 m.

=========  ===========  ==============  ==========  ===========  ===============  ========
level      subpixel px  RMS 0.5 / 1 m   dropout     blob holes   oblique from     flying
=========  ===========  ==============  ==========  ===========  ===============  ========
none       exact: the input unchanged (no quantization either; the robot rounds to mm itself)
low        0.05         0.6 / 2.4 mm    0.2 %       none         80 deg, p 0.5    0.1
medium     0.08         0.9 / 3.8 mm    1 %         2 %, 3 %     70 deg, p 0.8    0.3
high       0.16         1.9 / 7.5 mm    3 %         6 %, 5 %     60 deg, p 1.0    0.6
=========  ===========  ==============  ==========  ===========  ===============  ========

(blob holes: fraction of the image, blob size as a fraction of its width.) ``low`` is a D435 at
its best: native resolution, good exposure, a well-textured scene (measured D435i subpixel RMS
0.04 - 0.05 px at 0.3 - 0.5 m on a flat wall, fill rate 99.99 - 100 %); ``medium`` is Intel's
typical subpixel figure with the holes of a cluttered table top; ``high`` a worse case: twice
that subpixel error (what halving the resolution, or poor texture and exposure, does) and many
holes. The stereo shadow and the invalid band are geometry, present at every level but ``none``.

Sources, and which numbers are whose
------------------------------------
- Intel, "Tuning depth cameras for best performance" (Grunnet-Jepsen, Sweetser, Woodfill; the
  BKM white paper): ``Depth RMS error = Distance^2 * Subpixel / (focal length [px] * Baseline)``,
  focal length ``= 0.5 Xres / tan(HFOV/2)``, its worked example a D435 with HFOV 90 deg, Xres
  848, baseline 50 mm and subpixel 0.08; lower resolutions degrade depth precision and the
  minimum range scales with resolution. (The formula and example as quoted from it; its opening
  read directly.)
- Keselman, Woodfill, Grunnet-Jepsen, Bhowmik, "Intel RealSense Stereoscopic Depth Cameras",
  CVPR Workshops 2017 (arXiv 1705.05548), Eq. 1-2: ``z = f B / d`` and the derived error
  ``z^2 / (f B)`` times the (roughly constant) disparity error.
- librealsense, ``tools/depth-quality/readme.md``: the subpixel RMS metric, the RMS of ``BL FL /
  Z_i - BL FL / ZP_i`` over a fitted plane: the disparity-space error this model draws.
- Intel RealSense D400 Series datasheet, "Invalid depth band": depth uses the left imager as the
  stereo reference, leaving a band without depth at the left edge of the frame, ``B F / Z``
  pixels wide, wider for closer scenes (read in a summary of its sections 4.4 - 4.5).
- Intel community reply (2018): minimum depth distance 0.11 m for the D435.
- "RealSense D435i camera testing", the 4DFS foot-scanner project's report (jurc192.github.io,
  4DFS_updates): Depth Quality Tool on a wall, 848 x 480, default preset: subpixel RMS 0.05 /
  0.04 / 0.04 px and fill rate 99.99 / 100 / 100 % at 0.3 / 0.4 / 0.5 m.
- librealsense issues #4346 ("non-exist points appear between two planes", D435: object edges
  joined to the background by points that do not exist, worse at 2 m) and #12887 (points at
  object edges in front of or between surfaces): flying pixels at depth edges.
- Nguyen, Izadi, Lovell, "Modeling Kinect Sensor Noise for Improved 3D Reconstruction and
  Tracking", 3DIMPVT 2012 (abstract): a depth sensor's axial and lateral noise measured as
  functions of distance and of the surface's angle to the sensor; the oblique-hole parameters
  here are our own choice.

Our own choices (no source gives them): every dropout, blob, oblique and flying-pixel number,
the ``high`` level's subpixel error, the edge criterion (``edge_slope_deg`` = 85), and applying
each hole independently. Ahn et al. 2019 ("Analysis and Noise Modeling of the Intel RealSense
D435 for Mobile Robots") was not available to read; none of its numbers is used.

Speed: vectorized numpy on float32, one pass over the image per effect; per-pixel draws are
uint16 (a table lookup makes the normal ones). Measured on a 2-core machine at load 8 - 14: about
1 ms of CPU per 128 x 128 image and 8 ms per 640 x 480 one (``tests/envs/test_depth_noise.py``
holds it to a budget).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

LEVELS = ("none", "low", "medium", "high")
# The seed stream of an episode's depth noise, apart from its scene's: a generator seeded with
# [episode seed, DEPTH_NOISE_STREAM] (the simulated robot and the Panda env alike).
DEPTH_NOISE_STREAM = 0x5EED_DE97


@dataclass(frozen=True)
class DepthNoiseModel:
    """One noise level: a D4xx-class camera's geometry and how its depth fails (module docstring).

    Attributes:
        name: the level's name.
        exact: no noise at all: :func:`add_depth_noise` returns the input as float32 (``none``).
        baseline_m: distance between the two imagers, metres (D435: 0.050).
        sensor_width_px, sensor_hfov_deg: width and horizontal field of view of the images the
            stereo matcher runs on; they set ``f_s``, the focal length of the depth error.
        subpixel_rms_px: RMS disparity error of the matcher, pixels of the sensor's images.
        flying_prob: probability that a pixel next to a depth discontinuity flies.
        edge_slope_deg: a jump between 4-neighbours is a discontinuity when steeper than a
            surface at this angle to the view ray.
        shadow: holes where the right imager cannot see (occlusion shadow and invalid band).
        oblique_start_deg, oblique_dropout: hole probability rising linearly in cos(theta) from 0 at this
            incidence angle to ``oblique_dropout`` at 90 degrees.
        dropout: probability of a hole at any pixel.
        blob_dropout, blob_size: fraction of the image in blob holes, and their size as a
            fraction of the image width.
        min_depth_m: returns nearer than this are holes.
        depth_unit_m: the output's quantization step (1 mm).
    """

    name: str
    exact: bool = False
    baseline_m: float = 0.050
    sensor_width_px: int = 848
    sensor_hfov_deg: float = 90.0
    subpixel_rms_px: float = 0.08
    flying_prob: float = 0.0
    edge_slope_deg: float = 85.0
    shadow: bool = True
    oblique_start_deg: float = 90.0
    oblique_dropout: float = 0.0
    dropout: float = 0.0
    blob_dropout: float = 0.0
    blob_size: float = 0.03
    min_depth_m: float = 0.11
    depth_unit_m: float = 0.001

    def __post_init__(self) -> None:
        problems = []
        for name in ("flying_prob", "oblique_dropout", "dropout", "blob_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name}={getattr(self, name)} must be a probability in [0, 1]")
        for name in ("baseline_m", "sensor_width_px", "depth_unit_m", "blob_size"):
            if not getattr(self, name) > 0:
                problems.append(f"{name}={getattr(self, name)} must be > 0")
        if not 0 < self.sensor_hfov_deg < 180:
            problems.append(f"sensor_hfov_deg={self.sensor_hfov_deg} must be in (0, 180)")
        if not 0 < self.edge_slope_deg < 90:
            problems.append(f"edge_slope_deg={self.edge_slope_deg} must be in (0, 90)")
        if not 0 <= self.oblique_start_deg <= 90:
            problems.append(f"oblique_start_deg={self.oblique_start_deg} must be in [0, 90]")
        if self.subpixel_rms_px < 0 or self.min_depth_m < 0:
            problems.append("subpixel_rms_px and min_depth_m must be >= 0")
        if problems:
            raise ValueError(f"Invalid depth noise model {self.name!r}: " + "; ".join(problems) + ".")

    @property
    def sensor_focal_px(self) -> float:
        """``f_s``: the matcher's focal length in pixels, ``0.5 W / tan(HFOV / 2)``."""
        return 0.5 * self.sensor_width_px / math.tan(math.radians(self.sensor_hfov_deg) / 2)

    def rms_m(self, z_m: np.ndarray | float) -> np.ndarray | float:
        """Intel's depth RMS error at depth ``z_m`` (metres), ``z^2 subpixel / (f_s B)``, metres
        (before quantization, which adds ``depth_unit / sqrt(12)`` in quadrature). 0 if exact."""
        if self.exact:
            return 0.0 * np.asarray(z_m)
        return np.asarray(z_m) ** 2 * self.subpixel_rms_px / (self.sensor_focal_px * self.baseline_m)


_D435 = {"baseline_m": 0.050, "sensor_width_px": 848, "sensor_hfov_deg": 90.0, "min_depth_m": 0.11}
MODELS: dict[str, DepthNoiseModel] = {
    "none": DepthNoiseModel("none", exact=True, shadow=False),
    "low": DepthNoiseModel(
        "low", **_D435, subpixel_rms_px=0.05, flying_prob=0.1, oblique_start_deg=80.0,
        oblique_dropout=0.5, dropout=0.002,
    ),
    "medium": DepthNoiseModel(
        "medium", **_D435, subpixel_rms_px=0.08, flying_prob=0.3, oblique_start_deg=70.0,
        oblique_dropout=0.8, dropout=0.01, blob_dropout=0.02, blob_size=0.03,
    ),
    "high": DepthNoiseModel(
        "high", **_D435, subpixel_rms_px=0.16, flying_prob=0.6, oblique_start_deg=60.0,
        oblique_dropout=1.0, dropout=0.03, blob_dropout=0.06, blob_size=0.05,
    ),
}  # fmt: skip


def depth_noise_model(level: str | DepthNoiseModel) -> DepthNoiseModel:
    """The model of a level name (one of :data:`LEVELS`), or ``level`` itself when it is a model.

    Raises:
        ValueError: an unknown name, naming the known ones.
    """
    if isinstance(level, DepthNoiseModel):
        return level
    if level not in MODELS:
        raise ValueError(f"Unknown depth noise level {level!r}; choose one of {list(LEVELS)}.")
    return MODELS[level]


def add_depth_noise(
    depth_m: np.ndarray,
    intrinsics: np.ndarray,
    level: str | DepthNoiseModel,
    rng: np.random.Generator,
) -> np.ndarray:
    """What a D4xx-class camera returns for the exact depth ``depth_m`` (module docstring).

    Args:
        depth_m: (H, W) or (H, W, 1) exact z-depth along the optical axis, float metres, in the
            image of the camera's (left) depth imager; 0, negative, NaN and inf are no return.
        intrinsics: (3, 3) pinhole matrix of that image (OpenCV: x right, y down, z forward);
            its focal lengths and principal point set the shadow's width and the incidence angles.
        level: a name of :data:`LEVELS` or a :class:`DepthNoiseModel`.
        rng: the generator every random draw comes from, in a fixed order (disparity noise, one
            uniform per pixel for dropout and oblique holes, the blob field, the flying pixels).

    Returns:
        float32 metres of ``depth_m``'s shape: multiples of ``depth_unit_m`` (1 mm), 0 for no
        return. For an exact model (``none``), ``depth_m``'s values unchanged, as float32.
    """
    model = depth_noise_model(level)
    depth = np.asarray(depth_m)
    if not np.issubdtype(depth.dtype, np.floating):
        raise TypeError(
            f"depth_m must be float metres, got dtype {depth.dtype} (convert millimetres with * 0.001)."
        )
    shape = depth.shape
    if depth.ndim == 3 and shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or min(depth.shape) == 0:
        raise ValueError(f"depth_m must be (H, W) or (H, W, 1) with H, W >= 1, got shape {shape}.")
    K = np.asarray(intrinsics, dtype=np.float64)
    if K.shape != (3, 3) or not (K[0, 0] > 0 and K[1, 1] > 0):
        raise ValueError(f"intrinsics must be a 3x3 pinhole matrix with fx, fy > 0, got {K.tolist()}.")
    if model.exact:
        return np.array(depth_m, dtype=np.float32, copy=True)
    out = _noisy(depth.astype(np.float32), K, model, rng)
    return out.reshape(shape)


# --------------------------------------------------------------------------- internals

_BITS = 16  # per-pixel random draws are uint16: 65536 levels
_SCALE = float(1 << _BITS)


@functools.cache
def _normal_table() -> np.ndarray:
    """(65536,) float32 standard-normal quantiles at (k + 1/2) / 65536, scaled to unit variance:
    a uint16 draw looked up here is a normal draw (tails cut at about 4.2 sigma), cheaper than
    ``Generator.standard_normal`` over a whole image."""
    inv = NormalDist().inv_cdf
    table = np.array([inv((k + 0.5) / _SCALE) for k in range(1 << _BITS)], dtype=np.float64)
    return (table / np.sqrt(np.mean(table**2))).astype(np.float32)


def _noisy(z: np.ndarray, K: np.ndarray, model: DepthNoiseModel, rng: np.random.Generator) -> np.ndarray:
    h, w = z.shape
    z = np.fmax(z, np.float32(0))  # NaN and negative: no return
    if np.isinf(z).any():
        z[np.isinf(z)] = 0
    surface = z  # everything there, for the stereo shadow: too near to measure still occludes
    z = z * (z >= np.float32(model.min_depth_m))  # 3e. nearer than the minimum range: no return
    valid = z > 0
    fx, fy = float(K[0, 0]), float(K[1, 1])
    # The per-pixel draws, uint16 each: disparity noise, then holes.
    bits = rng.integers(0, 1 << _BITS, size=(2, h, w), dtype=np.uint16)

    # 1. Depth error: Gaussian in disparity, through z = f_s B / d (z = 0 stays 0: 1/inf).
    fb = np.float32(model.sensor_focal_px * model.baseline_m)
    with np.errstate(divide="ignore", invalid="ignore"):
        disparity = fb / z
        disparity += _normal_table()[bits[0]] * np.float32(model.subpixel_rms_px)
        out = fb / disparity  # negative where the noise crossed zero disparity: a hole below

    # Geometry of the exact depth: discontinuities, then incidence angles off them.
    slope = math.tan(math.radians(model.edge_slope_deg))
    edge = _discontinuities(z, valid, np.float32(slope / min(fx, fy)))

    # 3b-c. Random and oblique holes, from one draw per pixel.
    if model.oblique_dropout > 0 and model.oblique_start_deg < 90:
        p_oblique = _oblique_probability(z, valid & ~edge, K, model.oblique_start_deg, model.oblique_dropout)
        p_hole = p_oblique * np.float32(1 - model.dropout)
        p_hole += np.float32(model.dropout)
        holes = bits[1] < p_hole * np.float32(_SCALE)
    else:
        holes = bits[1] < np.uint16(round(model.dropout * _SCALE))
    if model.blob_dropout > 0:
        holes |= _blob_holes(h, w, model.blob_dropout, model.blob_size, rng)

    # 2. Flying pixels: each edge pixel with probability flying_prob, at a uniform position
    # between its depth and the far side's (one uint16 draw per edge pixel: below the threshold
    # it flies, and rescaled to [0, 1) it is the position).
    if model.flying_prob > 0:
        rows, cols = np.divmod(np.flatnonzero(edge), w)
        draws = rng.integers(0, 1 << _BITS, size=len(rows), dtype=np.uint16)
        threshold = max(1, round(model.flying_prob * _SCALE))
        fly = draws < threshold
        rows, cols = rows[fly], cols[fly]
        t = draws[fly].astype(np.float32) / np.float32(threshold)
        near = z[rows, cols]
        out[rows, cols] = near + t * (_across(z, valid, rows, cols) - near)

    # 3a. The stereo shadow and the invalid band, from the exact depth and the image's focal length.
    if model.shadow:
        holes |= _stereo_shadow(surface, surface > 0, np.float32(fx * model.baseline_m))
    # 4. Quantization to the depth unit (noise that took a depth under the minimum range: a hole).
    keep = valid & ~holes & (out >= model.min_depth_m)
    unit = np.float32(model.depth_unit_m)
    out = np.rint(out / unit)
    out *= unit
    out *= keep
    return out


def _discontinuities(z: np.ndarray, valid: np.ndarray, slope_per_px: np.float32) -> np.ndarray:
    """Pixels with a valid 4-neighbour across a depth jump ``> z * slope_per_px`` (the nearer
    depth); both sides of a jump are marked."""
    edge = np.zeros(z.shape, dtype=bool)
    for axis in (0, 1):
        a = (slice(None), slice(None, -1)) if axis else (slice(None, -1), slice(None))
        b = (slice(None), slice(1, None)) if axis else (slice(1, None), slice(None))
        jump = np.abs(z[b] - z[a]) > np.minimum(z[a], z[b]) * slope_per_px
        jump &= valid[a]
        jump &= valid[b]
        edge[a] |= jump
        edge[b] |= jump
    return edge


def _across(z: np.ndarray, valid: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """For pixels (rows, cols), the depth of the valid 4-neighbour that differs most from theirs."""
    h, w = z.shape
    here = z[rows, cols]
    best, far = np.zeros_like(here), here.copy()
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):
        r, c = np.clip(rows + dr, 0, h - 1), np.clip(cols + dc, 0, w - 1)
        depth = z[r, c]
        jump = np.abs(depth - here) * valid[r, c]
        better = jump > best
        best[better], far[better] = jump[better], depth[better]
    return far


def _oblique_probability(
    z: np.ndarray, candidates: np.ndarray, K: np.ndarray, start_deg: float, p_max: float
) -> np.ndarray:
    """(H, W) float32 probability of an oblique hole: rising linearly in cos(theta) from 0 at
    ``start_deg`` to ``p_max`` at grazing incidence (theta = 90 deg), theta the angle between the
    view ray and the surface normal. The normal is from central differences of the depth
    (``candidates`` excludes discontinuities, so no difference crosses one): for ``P = z (x, y,
    1)``, ``x = (u - cx)/fx``, it is proportional to ``(-fx z_u, -fy z_v, fx x z_u + fy y z_v +
    z)``, and ``cos = z / (|n| |(x, y, 1)|)``. Border pixels and pixels next to no return: 0.
    Images of 240 rows or more are evaluated on every second row and column, each value standing
    for its 2 x 2 block (the angle varies slowly; the holes are still drawn per pixel)."""
    h, w = z.shape
    fx, fy, cx, cy = float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])
    step = 2 if min(h, w) >= 240 else 1
    zs, cs = z[::step, ::step], candidates[::step, ::step]
    hs, ws = zs.shape
    p = np.zeros((hs, ws), dtype=np.float32)
    if hs < 3 or ws < 3:
        return np.zeros((h, w), dtype=np.float32)
    inner = cs[1:-1, 1:-1] & cs[:-2, 1:-1] & cs[2:, 1:-1] & cs[1:-1, :-2] & cs[1:-1, 2:]
    zc = zs[1:-1, 1:-1]
    n0 = (zs[1:-1, 2:] - zs[1:-1, :-2]) * np.float32(fx / (2 * step))
    n1 = (zs[2:, 1:-1] - zs[:-2, 1:-1]) * np.float32(fy / (2 * step))
    x, y, r2 = _rays(hs, ws, step, fx, fy, cx, cy)
    n2 = x * n0
    n2 += y * n1
    n2 += zc
    norm2 = n0 * n0
    norm2 += n1 * n1
    norm2 += n2 * n2
    norm2 *= r2
    with np.errstate(divide="ignore", invalid="ignore"):
        cos = zc / np.sqrt(norm2)
    cos_start = np.float32(math.cos(math.radians(start_deg)))
    ramp = np.clip((cos_start - cos) / cos_start, 0, 1) if cos_start > 0 else np.zeros_like(cos)
    ramp *= inner
    ramp *= np.float32(p_max)
    p[1:-1, 1:-1] = np.nan_to_num(ramp, copy=False)
    if step > 1:
        p = np.repeat(np.repeat(p, step, axis=0), step, axis=1)[:h, :w]
    return p


@functools.lru_cache(maxsize=16)
def _rays(hs: int, ws: int, step: int, fx: float, fy: float, cx: float, cy: float):
    """x (1, ws-2), y (hs-2, 1) of the inner pixels of a ``step``-subsampled grid, and |(x, y, 1)|^2."""
    x = ((np.arange(1, ws - 1, dtype=np.float32) * step - np.float32(cx)) / np.float32(fx))[None, :]
    y = ((np.arange(1, hs - 1, dtype=np.float32) * step - np.float32(cy)) / np.float32(fy))[:, None]
    r2 = x * x + y * y + 1
    for array in (x, y, r2):
        array.flags.writeable = False
    return x, y, r2


def _stereo_shadow(z: np.ndarray, valid: np.ndarray, focal_baseline: np.float32) -> np.ndarray:
    """Pixels of the left (reference) image that the right imager, ``B`` to the right, does not
    see: its column ``x_r = u - f B / z`` is left of its image, or some pixel to its right in the
    row lands left of ``x_r`` in the right image (it is nearer and hides it)."""
    h, w = z.shape
    with np.errstate(divide="ignore"):
        x_right = np.arange(w, dtype=np.float32)[None, :] - focal_baseline / z  # -inf where no return
    x_right[~valid] = np.inf
    suffix_min = np.minimum.accumulate(x_right[:, ::-1], axis=1)[:, ::-1]
    hidden = suffix_min[:, 1:] < x_right[:, :-1]
    out = x_right < -0.5
    out[:, :-1] |= hidden
    return out


def _blob_holes(h: int, w: int, fraction: float, size: float, rng: np.random.Generator) -> np.ndarray:
    """A (H, W) mask covering about ``fraction`` of the image in smooth blobs ``size * W`` across:
    a coarse Gaussian field, bilinearly upsampled, divided by its per-pixel standard deviation
    (so every pixel is N(0, 1)) and thresholded at the normal quantile of ``fraction``. Computed
    on a grid ``step`` times coarser than the image (blobs stay >= 4 grid pixels across), then
    repeated up."""
    cell = max(2.0, size * w)
    step = max(1, int(cell // 4))
    hs, ws = -(-h // step), -(-w // step)
    cell_s = cell / step
    gh, gw = int(math.ceil(hs / cell_s)) + 2, int(math.ceil(ws / cell_s)) + 2
    field = rng.standard_normal((gh, gw), dtype=np.float32)
    phase = rng.random(2, dtype=np.float32)  # the grid's offset, so blobs do not sit on a fixed grid

    def weights(n: int, offset: float):
        pos = np.arange(n, dtype=np.float32) / np.float32(cell_s) + offset
        i0 = np.floor(pos).astype(np.intp)
        t = pos - i0
        return i0, t, np.sqrt((1 - t) ** 2 + t**2)

    r0, rt, rs = weights(hs, phase[0])
    c0, ct, cs = weights(ws, phase[1])
    rows = field[r0] * (1 - rt)[:, None] + field[r0 + 1] * rt[:, None]
    smooth = rows[:, c0] * (1 - ct)[None, :] + rows[:, c0 + 1] * ct[None, :]
    threshold = np.float32(NormalDist().inv_cdf(fraction)) if fraction < 1 else np.float32(np.inf)
    mask = smooth < threshold * (rs[:, None] * cs[None, :])
    if step > 1:
        mask = np.repeat(np.repeat(mask, step, axis=0), step, axis=1)[:h, :w]
    return mask


def with_changes(level: str | DepthNoiseModel, **changes) -> DepthNoiseModel:
    """A level's model with some parameters changed (``dataclasses.replace``, checked)."""
    return dataclasses.replace(depth_noise_model(level), **changes)
