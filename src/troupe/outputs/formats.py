"""What each output writer accepts: its file suffixes and the video's size limits.

Light on purpose (no torch, no matplotlib): the command line checks an output's name and size here,
in a fraction of a second, before it reads a dance or loads a model.
"""

from __future__ import annotations

from troupe.constants import MAX_VIDEO_SIDE
from troupe.errors import TroupeError

#: ``troupe render``: H.264 video with the music as AAC.
VIDEO_SUFFIXES = (".mp4",)
#: ``troupe view``: one offline HTML page.
PAGE_SUFFIXES = (".html", ".htm")
#: ``troupe plot``: figures.
IMAGE_SUFFIXES = (".png",)


def check_video_size(width: int, height: int) -> None:
    """TroupeError (one line, naming ``--width`` / ``--height``) unless both are even whole numbers of
    pixels from 16 to :data:`troupe.constants.MAX_VIDEO_SIDE` (H.264 with yuv420p needs even sides)."""
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int) or not 16 <= value <= MAX_VIDEO_SIDE or value % 2:
            raise TroupeError(f"--{name} must be an even number of pixels from 16 to {MAX_VIDEO_SIDE}, "
                              f"got {value!r}")
