"""Where things are: image size, belt band, the two views and the worker, in px and cm.

World x runs along the belt in the direction of travel, 0 at the anterior view's centre; both
cameras see the belt moving +x. Everything that must agree between the renderer, the worker and
the truth file derives from this one object.
"""

from __future__ import annotations

from dataclasses import dataclass

CAMERAS: tuple[str, str] = ("anterior", "posterior")


@dataclass(frozen=True)
class Geometry:
    width: int = 640
    height: int = 480
    px_per_cm: float = 12.0
    distance_cm: float = 90.0  # anterior view centre to posterior view centre
    belt_y0: int = 60  # belt band rows [belt_y0, belt_y1): 360 px = 30 cm
    belt_y1: int = 420
    # Midway between the views: far enough from both that a removal or nudge, with the object's
    # size and shift, can never happen in sight of a camera.
    worker_cm: float = 45.0
    speed_cm_s: float = 50.0  # nominal belt speed

    @property
    def distance_px(self) -> int:
        return round(self.distance_cm * self.px_per_cm)

    @property
    def worker_px(self) -> int:
        return round(self.worker_cm * self.px_per_cm)

    def view_offset_px(self, camera: str) -> int:
        """World x (px) of the camera's image column 0."""
        centre = 0 if camera == "anterior" else self.distance_px
        return centre - self.width // 2

    @property
    def roi(self) -> tuple[int, int, int, int]:
        return (0, self.belt_y0, self.width, self.belt_y1)
