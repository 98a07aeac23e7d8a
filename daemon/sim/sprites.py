"""Generic sprite machinery: shading, gloss, shadow and premultiplied alpha.

Kinds (kinds.py) only describe an outline and a flat albedo; everything that makes a flat shape
look like a lit, solid object on a belt is done here once per instance, so the per-frame paste is a
cheap blend of precomputed arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

FloatImage = NDArray[np.float32]
Triple = tuple[float, float, float]


@dataclass(frozen=True)
class Shading:
    """How sprites are lit; part of the sprite cache key, so keep it small and hashable."""

    light: Triple = (-0.45, -0.55, 1.0)  # direction towards the light, canvas axes
    model: str = "dome"  # dome (Lambert + Blinn), wrap (softer terminator), flat (little relief)
    ambient_shift: float = 0.0  # added to each kind's ambient term
    gloss_scale: float = 1.0
    shadow_dir: tuple[float, float] = (0.8, 1.0)  # canvas direction the shadow falls in
    shadow_length: float = 1.0
    shadow_softness: float = 1.0  # < 1: hard edge; > 1: soft, spread
    shadow_opacity: float = 0.45


# In the default style light comes from the upper left and above, the same for every object and
# both cameras, so shading and shadows are consistent across the scene (shadows fall down and
# right); a style may put the light anywhere, and shadows then fall away from it.
DEFAULT_SHADING = Shading()
_WRAP = 0.5  # "wrap" shading: light reaches this far past the terminator (soft, diffuse look)
_FLAT_RELIEF = 0.3  # "flat" shading: bodies keep this fraction of their dome's slope


def _light_vectors(shading: Shading) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    light = np.array(shading.light, dtype=np.float32)
    light /= np.linalg.norm(light)
    half = light + np.array([0.0, 0.0, 1.0], dtype=np.float32)
    half /= np.linalg.norm(half)
    return light, half


def shadow_offset(half: float, finish_height: float, shading: Shading) -> float:
    return float(2.0 + 0.12 * half * finish_height) * shading.shadow_length


def shadow_sigma(half: float, shading: Shading) -> float:
    return (1.5 + 0.08 * half) * shading.shadow_softness


def canvas_margin(extent: float, shading: Shading) -> int:
    """Room around an outline of this extent for its shadow's offset and blur."""
    if shading == DEFAULT_SHADING:
        return 22
    reach = shadow_offset(extent, 1.2, shading) * max(map(abs, shading.shadow_dir))
    return int(math.ceil(max(22.0, 4.0 + reach + 3.0 * shadow_sigma(extent, shading))))


@dataclass(frozen=True)
class Sprite:
    """A ready-to-paste object: out = background * (1 - alpha) + premul."""

    premul: FloatImage  # H x W x 3, BGR already multiplied by alpha (0..255), +0.5 for rounding
    alpha: FloatImage  # H x W, 0..1, object plus its soft shadow
    keep: FloatImage  # H x W x 1, 1 - alpha: precomputed because it is used every frame
    anchor: tuple[int, int]  # (x, y) pixel that is placed at the object's position
    centre: tuple[float, float]  # circumscribing circle centre, sprite pixels
    radius: float  # circumscribing circle radius of the object itself (not its shadow)
    mask: NDArray[np.bool_]  # object pixels only, for contact tests between touching objects


@dataclass(frozen=True)
class Finish:
    """How the surface reflects light: matte potato versus glossy pepper."""

    ambient: float = 0.55
    gloss: float = 0.2  # specular strength, 0..1
    shininess: float = 20.0  # specular exponent: higher is a smaller, sharper highlight
    height: float = 1.0  # relative thickness: scales the shadow offset and shading depth


def polygon_mask(points: NDArray[np.float64], size: int) -> FloatImage:
    """Anti-aliased fill of an outline given in canvas pixel coordinates."""
    canvas = np.zeros((size, size), np.uint8)
    shift = 4  # sub-pixel vertex precision keeps small outlines smooth
    pts = np.round(points * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(canvas, [pts], 255, lineType=cv2.LINE_AA, shift=shift)
    return canvas.astype(np.float32) / 255.0


def smooth_noise(rng: np.random.Generator, shape: tuple[int, int], sigma: float) -> FloatImage:
    """Zero-mean, unit-variance noise with features about `sigma` pixels across."""
    noise = rng.standard_normal(shape).astype(np.float32)
    if sigma > 0:
        noise = np.asarray(cv2.GaussianBlur(noise, (0, 0), sigma), np.float32)
    std = float(noise.std())
    return noise / std if std > 0 else noise


def finish_sprite(mask: FloatImage, albedo: FloatImage, finish: Finish,
                  gloss_map: FloatImage | None = None,
                  shading: Shading = DEFAULT_SHADING) -> Sprite:
    """Shade a flat albedo as a dome, add gloss (scaled per pixel by gloss_map, if given) and a
    shadow, and crop to the visible pixels."""
    light, half_vec = _light_vectors(shading)
    solid = mask > 0.5
    dist = cv2.distanceTransform(solid.astype(np.uint8), cv2.DIST_L2, 5)
    half = max(float(dist.max()), 1.0)
    # A sphere's height at distance d from its rim; the same profile gives any flat outline a
    # plausible rounded body (a banana becomes a rounded tube, a potato a lumpy dome).
    d = np.clip(dist / half, 0.0, 1.0)
    height = np.sqrt(np.clip(1.0 - (1.0 - d) ** 2, 0.0, 1.0)) * half * finish.height
    height = cv2.GaussianBlur(height.astype(np.float32), (0, 0), 1.0)
    if shading.model == "flat":
        height = height * np.float32(_FLAT_RELIEF)
    gy, gx = np.gradient(height)
    normal = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    if shading.model == "wrap":
        lambert = np.clip((normal @ light + _WRAP) / (1.0 + _WRAP), 0.0, 1.0)
    else:
        lambert = np.clip(normal @ light, 0.0, 1.0)
    ambient = finish.ambient
    if shading.ambient_shift:
        ambient = float(np.clip(ambient + shading.ambient_shift, 0.0, 0.95))
    shade = ambient + (1.0 - ambient) * lambert
    gloss = finish.gloss * shading.gloss_scale if shading.gloss_scale != 1.0 else finish.gloss
    spec = gloss * np.clip(normal @ half_vec, 0.0, 1.0) ** finish.shininess
    if gloss_map is not None:
        spec = spec * gloss_map
    colour = albedo * shade[..., None] + 255.0 * spec[..., None]
    colour = np.clip(colour, 0.0, 255.0)

    # The shadow falls away from the light, further for taller objects; it is drawn black with
    # partial alpha so it darkens whatever belt texture lies under it.
    offset = shadow_offset(half, finish.height, shading)
    sdx, sdy = shading.shadow_dir
    m = np.array([[1, 0, offset * sdx], [0, 1, offset * sdy]], np.float32)
    size = mask.shape[0]
    shadow = cv2.warpAffine(mask, m, (size, size))
    shadow = cv2.GaussianBlur(shadow, (0, 0), shadow_sigma(half, shading)) * shading.shadow_opacity
    alpha = mask + shadow * (1.0 - mask)
    premul = colour * mask[..., None] + 0.5  # the paste truncates to uint8

    ys, xs = np.nonzero(alpha > 1.0 / 255.0)
    y0, y1, x0, x1 = ys.min(), ys.max() + 1, xs.min(), xs.max() + 1
    pts = np.column_stack(np.nonzero(solid)[::-1]).astype(np.float32)
    (ccx, ccy), radius = cv2.minEnclosingCircle(pts)
    c = size // 2
    return Sprite(
        premul=np.ascontiguousarray(premul[y0:y1, x0:x1], dtype=np.float32),
        alpha=np.ascontiguousarray(alpha[y0:y1, x0:x1], dtype=np.float32),
        keep=np.ascontiguousarray(1.0 - alpha[y0:y1, x0:x1, None], dtype=np.float32),
        anchor=(c - int(x0), c - int(y0)),
        centre=(float(ccx) - float(x0), float(ccy) - float(y0)),
        radius=float(radius) + 0.5,  # pixel centres to pixel edges
        mask=np.ascontiguousarray(solid[y0:y1, x0:x1]),
    )
