"""Where things are: image size, belt band, the two views and the worker, in px and cm.

Everything is laid out and drawn on a *belt canvas*: x runs along the belt in the direction of
travel (world x 0 at the anterior view's centre), y across it. The canvas is the camera image
turned so that the belt moves +x; `to_image` turns canvas pixels into the camera's image for the
scene's `direction` ("+x" left to right, "-x" right to left, "+y" top to bottom, "-y" bottom to
top), and `point_to_image` does the same for truth centres, so video and truth always agree.
Everything that must agree between the renderer, the worker and the truth file derives from
this one object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

CAMERAS: tuple[str, str] = ("anterior", "posterior")
DIRECTIONS: tuple[str, ...] = ("+x", "-x", "+y", "-y")

# The worker's hand moves an object by up to 1.5 of its radii, never more than this, and never
# so far that a camera could see it (worker.py caps each nudge by `worker_gap_cm`).
NUDGE_MAX_CM = 9.5
# Largest object radius of the paper's kinds at their largest scale (kinds.MAX_RADIUS_CM x 1.1).
PAPER_MAX_RADIUS_CM = 6.2
_SIGHT_MARGIN_CM = 0.5


@dataclass(frozen=True)
class Geometry:
    width: int = 640  # camera image, px
    height: int = 480
    px_per_cm: float = 12.0
    distance_cm: float = 90.0  # anterior view centre to posterior view centre
    belt_width_cm: float = 30.0  # centred across the view; wider than the view fills it
    direction: str = "+x"
    # Midway between the views unless set: far enough from both that a removal or nudge, with the
    # object's size and shift, can never happen in sight of a camera.
    worker_cm: float | None = None
    speed_cm_s: float = 50.0  # nominal belt speed

    @property
    def along_belt_x(self) -> bool:
        return self.direction in ("+x", "-x")

    @property
    def along_px(self) -> int:
        """Canvas width: the image's extent along the belt."""
        return self.width if self.along_belt_x else self.height

    @property
    def across_px(self) -> int:
        """Canvas height: the image's extent across the belt."""
        return self.height if self.along_belt_x else self.width

    @property
    def belt_y0(self) -> int:
        """Belt band on the canvas: rows [belt_y0, belt_y1)."""
        return max(0, (self.across_px - round(self.belt_width_cm * self.px_per_cm)) // 2)

    @property
    def belt_y1(self) -> int:
        return min(self.across_px, self.belt_y0 + round(self.belt_width_cm * self.px_per_cm))

    @property
    def worker_at_cm(self) -> float:
        return self.distance_cm / 2 if self.worker_cm is None else self.worker_cm

    @property
    def distance_px(self) -> int:
        return round(self.distance_cm * self.px_per_cm)

    @property
    def worker_px(self) -> int:
        return round(self.worker_at_cm * self.px_per_cm)

    @property
    def half_view_cm(self) -> float:
        return self.along_px / 2 / self.px_per_cm

    @property
    def worker_gap_cm(self) -> float:
        """Belt travel from the worker to the nearer view's edge."""
        return min(self.worker_at_cm, self.distance_cm - self.worker_at_cm) - self.half_view_cm

    def nudge_limit_px(self, radius_px: float) -> float:
        """How far an object of this radius may be moved at the worker and stay out of sight."""
        room = (self.worker_gap_cm - _SIGHT_MARGIN_CM) * self.px_per_cm - radius_px
        return max(0.0, min(NUDGE_MAX_CM * self.px_per_cm, room))

    def view_offset_px(self, camera: str) -> int:
        """World x (px) of the camera canvas' column 0."""
        centre = 0 if camera == "anterior" else self.distance_px
        return centre - self.along_px // 2

    @property
    def roi(self) -> tuple[int, int, int, int]:
        """The belt band in image pixels, x0 y0 x1 y1."""
        if self.along_belt_x:
            return (0, self.belt_y0, self.width, self.belt_y1)
        return (self.belt_y0, 0, self.belt_y1, self.height)

    def to_image(self, canvas: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The camera image showing a belt canvas (a view, never a copy, for "+x")."""
        if self.direction == "+x":
            return canvas
        if self.direction == "-x":
            return np.asarray(cv2.flip(canvas, 1))
        turned = np.ascontiguousarray(canvas.transpose(1, 0, 2))
        return turned if self.direction == "+y" else np.asarray(cv2.flip(turned, 0))

    def point_to_image(self, x: float, y: float) -> tuple[float, float]:
        """A canvas point (pixel-index coordinates) in the camera image."""
        if self.direction == "+x":
            return x, y
        if self.direction == "-x":
            return self.width - 1 - x, y
        if self.direction == "+y":
            return y, x
        return y, self.height - 1 - x

    def vector_to_image(self, dx: float, dy: float) -> tuple[float, float]:
        """A canvas displacement in image axes."""
        x0, y0 = self.point_to_image(0.0, 0.0)
        x1, y1 = self.point_to_image(dx, dy)
        return x1 - x0, y1 - y0

    @property
    def mirrored(self) -> bool:
        """Whether canvas-to-image flips handedness (a turn then reads the other way round)."""
        return self.direction in ("-x", "+y")

    def validate(self, max_radius_cm: float = PAPER_MAX_RADIUS_CM) -> None:
        """A clear error for a scene that cannot be filmed as asked."""
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {', '.join(DIRECTIONS)}, "
                             f"got {self.direction!r}")
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError(f"frame size must be 16..4096 px each way, got "
                             f"{self.width}x{self.height}")
        for name, v in (("px_per_cm", self.px_per_cm), ("distance_cm", self.distance_cm),
                        ("belt_width_cm", self.belt_width_cm), ("speed_cm_s", self.speed_cm_s)):
            if not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name} must be > 0, got {v}")
        if self.belt_y1 - self.belt_y0 < 8 * self.px_per_cm:
            raise ValueError(f"belt_width_cm {self.belt_width_cm:g} leaves "
                             f"{self.belt_y1 - self.belt_y0} px of belt in view; need >= 8 cm")
        clearance = max_radius_cm + 2 * _SIGHT_MARGIN_CM  # a removal happens out of sight
        if self.worker_gap_cm < clearance:
            need = 2 * (self.half_view_cm + clearance)
            raise ValueError(
                f"distance_cm {self.distance_cm:g} is too short for views "
                f"{2 * self.half_view_cm:.1f} cm long ({self.along_px} px at "
                f"{self.px_per_cm:g} px/cm) and objects up to {max_radius_cm:.1f} cm in radius: "
                f"the worker between them would be in sight; need distance_cm >= {need:.1f}")
