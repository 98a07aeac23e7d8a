"""A recording's capture stamps, from a timestamps file beside the video.

A video file written at a constant frame rate cannot show that its camera lost frames: its
container stamps every frame index / fps. Where the recorder knew better, it writes the stamps
down, one per frame, in milliseconds, as mkvmerge's "timestamp format v2" (what `mkvextract
timestamps_v2` and `ffprobe -show_entries frame=pts_time` give, times 1000): lines starting with
'#' are comments, every other line is one frame's stamp. The file is named in the scene config
(`[cameras.anterior] timestamps = "anterior.timestamps.txt"`); without one a recording's frame
time is its index / fps. Nothing estimates gaps: a frame's time is what its stamp says."""

from __future__ import annotations

import math
from pathlib import Path

from daemon.errors import SourceError


def load_timestamps(path: str | Path) -> list[float]:
    """Seconds per frame, in file order; strictly increasing, or an error naming file and line."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SourceError(f"{path}: timestamps file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise SourceError(f"{path}: cannot read timestamps: {e}") from None
    stamps: list[float] = []
    for n, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            ms = float(line)
        except ValueError:
            raise SourceError(f"{path}:{n}: {line!r} is not a time in milliseconds") from None
        if not math.isfinite(ms) or (stamps and ms / 1000.0 <= stamps[-1]):
            raise SourceError(f"{path}:{n}: {line!r} does not come after the stamp before it")
        stamps.append(ms / 1000.0)
    if not stamps:
        raise SourceError(f"{path}: holds no timestamps")
    return stamps


def format_timestamps(seconds: list[float]) -> str:
    """The file load_timestamps reads: a v2 header, then one stamp in ms per line."""
    return "# timestamp format v2\n" + "".join(f"{1000.0 * s:.6f}\n" for s in seconds)
