"""Video in and out.

Writing: H.264 in MP4 (plays in web browsers and on phones) through the ffmpeg binary that the
`imageio-ffmpeg` package ships, because OpenCV's wheel has no H.264 encoder (REFERENCE §5). When no
ffmpeg is available the writer falls back to OpenCV's MPEG-4 Part 2 ('mp4v') and says so: that file
plays in desktop players but not in browsers. Frames go to a temporary name in the target folder,
renamed when the video is complete, so a failed render leaves nothing half-written.

Reading: the athlete's own video, frame by time, with OpenCV.
"""

from __future__ import annotations

import logging
import os
import struct
from pathlib import Path
from types import TracebackType

import numpy as np

from .errors import BigeError

log = logging.getLogger("bige")


def _ffmpeg() -> str | None:
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:
        return None


class VideoWriter:
    """Frames (height, width, 3) uint8 BGR -> an MP4 file. Use as a context manager."""

    def __init__(self, path: str | Path, size: tuple[int, int], fps: float) -> None:
        width, height = size
        if width % 2 or height % 2:
            raise BigeError(f"{path}: frame size {width}x{height} must be even for H.264")
        self.path, self.size, self.fps = Path(path), size, fps
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.temp = self.path.with_name(f".{self.path.stem}.partial{self.path.suffix}")
        self.frames = 0
        self.codec = "h264" if _ffmpeg() else "mp4v"
        if self.codec == "h264":
            import imageio_ffmpeg

            self._pipe = imageio_ffmpeg.write_frames(
                str(self.temp), size, pix_fmt_in="bgr24", pix_fmt_out="yuv420p", fps=fps,
                codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
                output_params=["-crf", "20", "-preset", "veryfast", "-movflags", "+faststart"])
            self._pipe.send(None)
        else:
            import cv2

            log.warning("no H.264 encoder (pip install imageio-ffmpeg): writing MPEG-4 Part 2, "
                        "which desktop players open but web browsers do not")
            self._cv = cv2.VideoWriter(str(self.temp), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
            if not self._cv.isOpened():
                raise BigeError(f"{self.path}: OpenCV cannot write this video")

    def write(self, frame: np.ndarray) -> None:
        if frame.shape != (self.size[1], self.size[0], 3) or frame.dtype != np.uint8:
            raise BigeError(f"{self.path}: frame of shape {frame.shape} {frame.dtype}, "
                            f"expected ({self.size[1]}, {self.size[0]}, 3) uint8")
        if self.codec == "h264":
            self._pipe.send(np.ascontiguousarray(frame))
        else:
            self._cv.write(frame)
        self.frames += 1

    def _finish(self) -> None:
        if self.codec == "h264":
            self._pipe.close()
        else:
            self._cv.release()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        try:
            self._finish()
        finally:
            if kind is None and self.frames:
                os.replace(self.temp, self.path)
            else:
                self.temp.unlink(missing_ok=True)


class VideoSource:
    """The athlete's video: the frame shown at a given time (the motion's time axis)."""

    def __init__(self, path: str | Path, offset_s: float = 0.0) -> None:
        import cv2

        self.path = Path(path)
        if not self.path.is_file():
            raise BigeError(f"{self.path}: no such video")
        self._capture = cv2.VideoCapture(str(self.path))
        if not self._capture.isOpened():
            raise BigeError(f"{self.path}: OpenCV cannot read this video")
        self.fps = float(self._capture.get(cv2.CAP_PROP_FPS)) or 30.0
        self.frame_count = int(self._capture.get(cv2.CAP_PROP_FRAME_COUNT))
        self.size = (int(self._capture.get(cv2.CAP_PROP_FRAME_WIDTH)),
                     int(self._capture.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        self.offset_s = offset_s
        self._index, self._frame = -1, np.zeros((self.size[1], self.size[0], 3), np.uint8)

    def at(self, time_s: float) -> np.ndarray:
        """The frame nearest `time_s`; reading forward only, as renders do (seeks when going back)."""
        import cv2

        wanted = int(round((time_s + self.offset_s) * self.fps))
        wanted = min(max(wanted, 0), max(self.frame_count - 1, 0))
        if wanted < self._index:
            self._capture.set(cv2.CAP_PROP_POS_FRAMES, wanted)
            self._index = wanted - 1
        while self._index < wanted:
            ok, frame = self._capture.read()
            if not ok:
                break
            self._index += 1
            self._frame = frame
        return self._frame


def mp4_video_codec(path: str | Path) -> str:
    """The sample-entry code of an MP4's video track ('avc1' for H.264, 'mp4v', ...), read from
    the container's boxes (moov/trak/mdia/minf/stbl/stsd), no decoder needed."""
    data = Path(path).read_bytes()
    containers = {b"moov", b"trak", b"mdia", b"minf", b"stbl"}

    def walk(start: int, end: int) -> str | None:
        at = start
        while at + 8 <= end:
            size, kind = struct.unpack(">I4s", data[at : at + 8])
            header = 8
            if size == 1:
                size, header = struct.unpack(">Q", data[at + 8 : at + 16])[0], 16
            elif size == 0:
                size = end - at
            if size < header:
                break
            if kind in containers:
                found = walk(at + header, at + size)
                if found:
                    return found
            elif kind == b"stsd" and at + header + 16 <= end:
                # version/flags (4), entry count (4), then the first entry: size (4), code (4)
                code = data[at + header + 12 : at + header + 16].decode("latin-1")
                if code not in ("soun", "mp4a"):
                    return code
            at += size
        return None

    found = walk(0, len(data))
    if found is None:
        raise BigeError(f"{path}: no video track found in the MP4 container")
    return found
