"""Coaching overlay videos: skeletons from forward kinematics drawn with OpenCV.

A Scene is one or more motions (Tracks). The first is the athlete, drawn solid; the others are
targets, drawn as translucent ghosts. Every track is split into its reps and the targets are aligned
to the athlete by squat-cycle percent: at each output frame the athlete is at some percent of one of
its reps, and each target is shown at the same percent of its own rep. Each track is put into a
display frame of its own: pelvis (x, z) at the start of its first rep at the origin, its ground
(lowest foot points) at y = 0, its heading turned to +X, so athlete and target stand on each other.

Panels, side by side: the athlete's video with every skeleton projected by its camera (optional),
then sagittal and frontal views (OpenSim's ground frame: X forward, Y up, Z right), then an info
panel with the legend, live knee/hip flexion and pelvis tilt in degrees, and left/right activation
bars of the constraint's muscle (surrogate-predicted) with the constraint band drawn.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bundle import Bundle
from .camera import Camera
from .coordinates import INDEX, MUSCLES
from .errors import BigeError
from .motion import Motion
from .segment import find_reps, rep_kinematics
from .skeleton import Skeleton
from .video import VideoSource, VideoWriter

Color = tuple[int, int, int]
ATHLETE: Color = (40, 130, 255)      # BGR orange
GHOSTS: tuple[Color, ...] = ((255, 200, 0), (90, 220, 90), (230, 90, 230), (60, 60, 240))
BACKGROUND: Color = (28, 28, 28)
TEXT: Color = (235, 235, 235)
GHOST_ALPHA = 0.55
FONT = 0    # cv2.FONT_HERSHEY_SIMPLEX
PANEL = (420, 540)                   # width, height of one view panel
INFO_WIDTH = 300
VIEWS = ("side", "front")


@dataclass(frozen=True)
class RenderOptions:
    views: tuple[str, ...] = VIEWS
    slow: float = 1.0                # 0.5 = half speed
    fps: float = 30.0
    muscle: str = "vasmed"
    band: tuple[float, float] | None = (0.25, 0.35)

    def __post_init__(self) -> None:
        unknown = set(self.views) - set(VIEWS)
        if unknown:
            raise BigeError(f"unknown view(s) {', '.join(sorted(unknown))}; known: {', '.join(VIEWS)}")
        if not 0.05 <= self.slow <= 4.0:
            raise BigeError(f"--slow must be between 0.05 and 4, got {self.slow}")


@dataclass
class Track:
    """One motion prepared for drawing: FK in its display frame, reps, angles, activations."""

    label: str
    motion: Motion
    ghost: bool
    color: Color
    reps: list[tuple[float, float]]
    joints: np.ndarray               # (T, J, 3) display frame
    contacts: np.ndarray             # (T, C, 3) display frame
    origin: np.ndarray               # (3,) display frame -> ground: p = Ry(heading) p_c + origin
    heading: float
    activation: np.ndarray           # (reps, F, 2) right, left of the constraint's muscle
    angles: dict[str, np.ndarray] = field(default_factory=dict)   # degrees, (T,)

    def frame_at(self, time_s: float) -> float:
        return float(np.interp(time_s, self.motion.time, np.arange(self.motion.n_frames)))

    def time_at(self, rep: int, percent: float) -> float:
        start, end = self.reps[rep % len(self.reps)]
        return start + percent * (end - start)


def _lerp(array: np.ndarray, frame: float) -> np.ndarray:
    """array[frame] for a fractional frame index, linearly interpolated."""
    if len(array) == 1:
        return array[0]
    i = min(int(frame), len(array) - 2)
    w = frame - i
    return array[i] * (1 - w) + array[i + 1] * w


def _yaw(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rep_spans(motion: Motion) -> list[tuple[float, float]]:
    """The motion's reps, or the whole motion as one rep when none is found (a generated sample)."""
    reps = find_reps(motion)
    return [(r.start, r.end) for r in reps] or [(float(motion.time[0]), float(motion.time[-1]))]


def _activations(bundle: Bundle, motion: Motion, reps: list[tuple[float, float]], muscle: str) -> np.ndarray:
    """(reps, F, 2) surrogate activations of `muscle` (right, left) over each rep's cycle."""
    qs, _ = rep_kinematics(motion, reps, bundle.frames)
    a = bundle.activations(bundle.normalise(qs))
    return a[..., [MUSCLES.index(f"{muscle}_r"), MUSCLES.index(f"{muscle}_l")]].astype(np.float64)


def make_track(motion: Motion, label: str, ghost: bool, color: Color, skeleton: Skeleton,
               bundle: Bundle | None, muscle: str) -> Track:
    from .kinematics import forward_kinematics

    reps = rep_spans(motion)
    pose = forward_kinematics(skeleton, motion.q)
    pelvis = skeleton.body_names.index("pelvis")
    first = (motion.time >= reps[0][0]) & (motion.time <= reps[0][1])
    forward = pose.body_rotations[first, pelvis, :, 0].mean(axis=0)
    heading = math.atan2(-forward[2], forward[0])
    start = int(np.argmax(first))
    ground = (float(np.percentile(pose.contact_points[..., 1].min(axis=1), 2))
              if pose.contact_points.shape[1] else float(pose.joint_centers[..., 1].min()))
    origin = np.array([pose.body_positions[start, pelvis, 0], ground, pose.body_positions[start, pelvis, 2]])
    turn = _yaw(-heading)
    joints = (pose.joint_centers - origin) @ turn.T
    contacts = (pose.contact_points - origin) @ turn.T
    degrees = np.degrees(motion.q)
    angles = {name: degrees[:, INDEX[name]] for name in
              ("knee_angle_r", "knee_angle_l", "hip_flexion_r", "hip_flexion_l", "pelvis_tilt")}
    activation = (_activations(bundle, motion, reps, muscle) if bundle is not None
                  else np.zeros((len(reps), 2, 2)))
    return Track(label, motion, ghost, color, reps, joints, contacts, origin, heading, activation, angles)


@dataclass(frozen=True)
class Frame:
    """Where every track is at one output frame."""

    time: float                       # the athlete's time
    rep: int
    percent: float
    frames: tuple[float, ...]         # fractional frame index of each track


def timeline(tracks: Sequence[Track], options: RenderOptions) -> list[Frame]:
    """Output frames over the athlete's reps, every target at the same cycle percent."""
    athlete = tracks[0]
    start, end = athlete.reps[0][0], athlete.reps[-1][1]
    step = options.slow / options.fps
    out = []
    for t in np.arange(start, end + 1e-9, step):
        rep, percent = len(athlete.reps) - 1, 1.0
        for k, (s, e) in enumerate(athlete.reps):
            if t < s:                      # standing before rep k: hold the previous rep's end
                rep, percent = max(k - 1, 0), 1.0 if k else 0.0
                break
            if t <= e:
                rep, percent = k, (t - s) / max(e - s, 1e-9)
                break
        frames = [athlete.frame_at(float(t))]
        frames += [track.frame_at(track.time_at(rep, percent)) for track in tracks[1:]]
        out.append(Frame(float(t), rep, float(percent), tuple(frames)))
    return out


class Skeleton2D:
    """Which joint centres to join with bones, and which contact points make each foot."""

    def __init__(self, skeleton: Skeleton) -> None:
        joints = skeleton.joints
        child_joint = {j.child: i for i, j in enumerate(joints)}
        self.bones = [(child_joint[j.parent], i) for i, j in enumerate(joints)
                      if j.parent in child_joint and "patella" not in j.child]
        shoulders = [i for i, j in enumerate(joints) if j.child.startswith("humerus")]
        self.shoulders = shoulders if len(shoulders) == 2 else []
        self.back = child_joint.get("torso")
        self.feet = [[c for c, p in enumerate(skeleton.contacts) if p.body.endswith(side)]
                     for side in ("_r", "_l")]
        self.knees = [i for i, j in enumerate(joints) if j.child.startswith("tibia")]


class Painter:
    """Draws the scene's frames; views keep one scale over the whole render so nothing jumps."""

    def __init__(self, tracks: Sequence[Track], skeleton: Skeleton, options: RenderOptions,
                 video: VideoSource | None = None, camera: Camera | None = None) -> None:
        self.tracks, self.options, self.video, self.camera = list(tracks), options, video, camera
        self.shape = Skeleton2D(skeleton)
        self.width, self.height = PANEL
        points = np.concatenate([np.concatenate([t.joints.reshape(-1, 3), t.contacts.reshape(-1, 3)])
                                 for t in tracks])
        margin = 40
        top = max(float(points[:, 1].max()) + 0.15, 0.5)
        ranges = {"side": np.ptp(points[:, 0]) + 0.3, "front": np.ptp(points[:, 2]) + 0.3}
        self.scale = min((self.height - 2 * margin) / top,
                         *[(self.width - 2 * margin) / ranges[v] for v in options.views or VIEWS])
        self.center = {"side": float(points[:, 0].min() + points[:, 0].max()) / 2,
                       "front": -float(points[:, 2].min() + points[:, 2].max()) / 2}
        self.ground_px = self.height - margin
        if video is not None:
            w, h = video.size
            self.video_width = int(round(self.height * w / h / 2)) * 2
        else:
            self.video_width = 0

    # ------------------------------------------------------------ geometry

    def to_view(self, view: str, p: np.ndarray) -> np.ndarray:
        u = p[..., 0] if view == "side" else -p[..., 2]
        x = self.width / 2 + self.scale * (u - self.center[view])
        y = self.ground_px - self.scale * p[..., 1]
        return np.stack([x, y], axis=-1)

    def to_world(self, p: np.ndarray) -> np.ndarray:
        """Display frame -> the athlete's ground frame (targets stand where the athlete stands)."""
        athlete = self.tracks[0]
        return p @ _yaw(athlete.heading).T + athlete.origin

    def to_video(self, p: np.ndarray) -> np.ndarray:
        assert self.camera is not None and self.video is not None
        pixels = self.camera.project(self.to_world(p))
        return pixels * (self.video_width / self.video.size[0])

    # ------------------------------------------------------------ drawing

    def _skeleton(self, image: np.ndarray, pts: np.ndarray, feet: list[np.ndarray], color: Color,
                  thickness: int) -> None:
        import cv2

        def ipt(p: np.ndarray) -> tuple[int, int]:
            return int(round(p[0])), int(round(p[1]))

        for a, b in self.shape.bones:
            cv2.line(image, ipt(pts[a]), ipt(pts[b]), color, thickness, cv2.LINE_AA)
        for foot in feet:
            if len(foot) >= 3:
                hull = cv2.convexHull(np.round(foot).astype(np.int32))
                cv2.polylines(image, [hull], True, color, max(1, thickness - 1), cv2.LINE_AA)
        if self.shape.shoulders:
            neck = (pts[self.shape.shoulders[0]] + pts[self.shape.shoulders[1]]) / 2
            if self.shape.back is not None:
                cv2.line(image, ipt(pts[self.shape.back]), ipt(neck), color, thickness, cv2.LINE_AA)
            radius = max(4, int(0.1 * self.scale))
            up = neck - pts[self.shape.back] if self.shape.back is not None else np.array([0.0, -1.0])
            up = up / (np.linalg.norm(up) + 1e-9)
            cv2.circle(image, ipt(neck + up * radius * 1.3), radius, color, thickness, cv2.LINE_AA)
        for p in pts:
            cv2.circle(image, ipt(p), thickness + 1, color, -1, cv2.LINE_AA)

    def _blend(self, image: np.ndarray, layer: np.ndarray, mask: np.ndarray) -> None:
        image[mask] = (GHOST_ALPHA * layer[mask] + (1 - GHOST_ALPHA) * image[mask]).astype(np.uint8)

    def _draw_tracks(self, image: np.ndarray, project: Callable[[np.ndarray], np.ndarray],
                     frame: Frame) -> None:
        """Ghosts first (translucent), the athlete on top."""
        import cv2

        order = sorted(range(len(self.tracks)), key=lambda i: not self.tracks[i].ghost)
        for i in order:
            track = self.tracks[i]
            joints = project(_lerp(track.joints, frame.frames[i]))
            contacts = project(_lerp(track.contacts, frame.frames[i]))
            feet = [contacts[f] for f in self.shape.feet]
            if track.ghost:
                layer = np.zeros_like(image)
                self._skeleton(layer, joints, feet, track.color, 5)
                self._blend(image, layer, layer.any(axis=2))
            else:
                self._skeleton(image, joints, feet, track.color, 3)
            for k in self.shape.knees[:1]:
                degrees = _lerp(track.angles["knee_angle_r"], frame.frames[i])
                x, y = joints[k]
                cv2.putText(image, f"{degrees:.0f}", (int(x) + 8, int(y)), FONT, 0.45, track.color, 1,
                            cv2.LINE_AA)

    def view_panel(self, view: str, frame: Frame) -> np.ndarray:
        import cv2

        image = np.full((self.height, self.width, 3), BACKGROUND, np.uint8)
        cv2.line(image, (0, self.ground_px), (self.width, self.ground_px), (130, 130, 130), 2)
        if view == "side":
            for i, track in enumerate(self.tracks):   # squat depth: lowest pelvis height this rep
                rep = frame.rep % len(track.reps)
                s, e = track.reps[rep]
                inside = (track.motion.time >= s) & (track.motion.time <= e)
                low = float(track.joints[inside, 0, 1].min())
                y = int(self.ground_px - self.scale * low)
                for x in range(0, self.width, 16):
                    cv2.line(image, (x, y), (x + 8, y), track.color, 1)
                if i == 0:
                    cv2.putText(image, "depth", (4, y - 4), FONT, 0.4, track.color, 1, cv2.LINE_AA)
        self._draw_tracks(image, lambda p: self.to_view(view, p), frame)
        cv2.putText(image, "sagittal (right side)" if view == "side" else "frontal", (10, 22), FONT,
                    0.55, TEXT, 1, cv2.LINE_AA)
        return image

    def video_panel(self, frame: Frame) -> np.ndarray:
        import cv2

        assert self.video is not None
        picture = cv2.resize(self.video.at(frame.time), (self.video_width, self.height))
        self._draw_tracks(picture, self.to_video, frame)
        return picture

    def info_panel(self, frame: Frame) -> np.ndarray:
        import cv2

        image = np.full((self.height, INFO_WIDTH, 3), (18, 18, 18), np.uint8)
        athlete = self.tracks[0]
        cv2.putText(image, f"rep {frame.rep + 1}/{len(athlete.reps)}  cycle {100 * frame.percent:3.0f}%",
                    (10, 24), FONT, 0.55, TEXT, 1, cv2.LINE_AA)
        cv2.putText(image, f"t {frame.time:.2f} s", (10, 46), FONT, 0.5, (180, 180, 180), 1, cv2.LINE_AA)
        y = 74
        for i, track in enumerate(self.tracks):
            f = frame.frames[i]
            a = {k: float(_lerp(v, f)) for k, v in track.angles.items()}
            cv2.rectangle(image, (10, y - 11), (24, y + 1), track.color, -1)
            style = "ghost" if track.ghost else "solid"
            cv2.putText(image, f"{track.label[:26]} ({style})", (30, y), FONT, 0.45, track.color, 1,
                        cv2.LINE_AA)
            lines = (f"knee   R {a['knee_angle_r']:5.1f}  L {a['knee_angle_l']:5.1f} deg",
                     f"hip    R {a['hip_flexion_r']:5.1f}  L {a['hip_flexion_l']:5.1f} deg",
                     f"pelvis tilt {a['pelvis_tilt']:6.1f} deg")
            for k, text in enumerate(lines):
                cv2.putText(image, text, (30, y + 18 + 16 * k), FONT, 0.42, TEXT, 1, cv2.LINE_AA)
            y += 78
        self._bars(image, frame, top=max(y + 10, 300))
        return image

    def _bars(self, image: np.ndarray, frame: Frame, top: int) -> None:
        import cv2

        o = self.options
        bottom = self.height - 30
        height = bottom - top - 20
        cv2.putText(image, f"{o.muscle} activation (surrogate)", (10, top), FONT, 0.45, TEXT, 1, cv2.LINE_AA)
        n = len(self.tracks)
        width = max(8, min(28, (INFO_WIDTH - 40) // (2 * n + 1)))
        x0 = 20
        if o.band is not None:
            lo, hi = (bottom - int(height * b) for b in o.band)
            band = image.copy()
            cv2.rectangle(band, (x0 - 6, hi), (INFO_WIDTH - 14, lo), (60, 120, 60), -1)
            cv2.addWeighted(band, 0.5, image, 0.5, 0, image)
            cv2.putText(image, f"band {o.band[0]:g}-{o.band[1]:g}", (INFO_WIDTH - 110, hi - 4), FONT, 0.38,
                        (120, 220, 120), 1, cv2.LINE_AA)
        for i, track in enumerate(self.tracks):
            rep = frame.rep % len(track.activation)
            cycle = track.activation[rep]
            percent = frame.percent if i else float(np.clip(
                (frame.time - track.reps[rep][0]) / max(track.reps[rep][1] - track.reps[rep][0], 1e-9), 0, 1))
            values = _lerp(cycle, percent * (len(cycle) - 1))
            for side, value in enumerate(values):         # right, left
                x = x0 + (2 * i + side) * (width + 4) + i * 8
                cv2.rectangle(image, (x, bottom - int(height * float(value))), (x + width, bottom),
                              track.color, -1 if side == 0 else 2)
                cv2.putText(image, "RL"[side], (x + width // 3, bottom + 14), FONT, 0.38, TEXT, 1,
                            cv2.LINE_AA)
        cv2.line(image, (x0 - 6, bottom), (INFO_WIDTH - 14, bottom), (150, 150, 150), 1)

    def compose(self, frame: Frame) -> np.ndarray:
        panels = []
        if self.video is not None and self.camera is not None:
            panels.append(self.video_panel(frame))
        panels += [self.view_panel(v, frame) for v in self.options.views]
        panels.append(self.info_panel(frame))
        return np.concatenate(panels, axis=1)

    def sheet(self, percents: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0)) -> np.ndarray:
        """Key frames of the athlete's first rep side by side (sagittal view), like the paper's
        Figure 3, with the legend under them."""
        import cv2

        tiles = []
        athlete = self.tracks[0]
        for p in percents:
            t = athlete.time_at(0, p)
            frames = tuple([athlete.frame_at(t)] + [tr.frame_at(tr.time_at(0, p)) for tr in self.tracks[1:]])
            tile = self.view_panel("side", Frame(t, 0, p, frames))
            cv2.putText(tile, f"{100 * p:.0f}% of the squat cycle", (10, 48), FONT, 0.55, TEXT, 1,
                        cv2.LINE_AA)
            tiles.append(tile)
        row = np.concatenate(tiles, axis=1)
        legend = np.full((36, row.shape[1], 3), (18, 18, 18), np.uint8)
        x = 10
        for track in self.tracks:
            cv2.rectangle(legend, (x, 10), (x + 16, 26), track.color, -1)
            text = f"{track.label} ({'ghost' if track.ghost else 'solid'})"
            cv2.putText(legend, text, (x + 22, 24), FONT, 0.5, TEXT, 1, cv2.LINE_AA)
            x += 40 + 9 * len(text)
        return np.concatenate([row, legend], axis=0)


def build_tracks(motions: Sequence[Motion], labels: Sequence[str], skeleton: Skeleton,
                 bundle: Bundle | None, muscle: str) -> list[Track]:
    return [make_track(m, label, i > 0, ATHLETE if i == 0 else GHOSTS[(i - 1) % len(GHOSTS)],
                       skeleton, bundle, muscle)
            for i, (m, label) in enumerate(zip(motions, labels, strict=True))]


def render(tracks: Sequence[Track], skeleton: Skeleton, out: Path | None, sheet: Path | None = None,
           options: RenderOptions = RenderOptions(), video: VideoSource | None = None,
           camera: Camera | None = None, progress: Callable[[int, int], None] | None = None) -> dict:
    """Write the overlay video (out) and/or the contact sheet; returns what was written."""
    import time

    import cv2

    from .motion_io import atomic_write_bytes

    if out is None and sheet is None:
        raise BigeError("nothing to render: give --out FILE.mp4 and/or --sheet FILE.png")
    if (video is None) != (camera is None):
        raise BigeError("--video and --camera go together")
    painter = Painter(tracks, skeleton, options, video, camera)
    result: dict = {"tracks": [t.label for t in tracks], "reps": [len(t.reps) for t in tracks]}
    if out is not None:
        frames = timeline(tracks, options)
        first = painter.compose(frames[0])
        height, width = first.shape[:2]
        started = time.perf_counter()
        with VideoWriter(out, (width, height), options.fps) as writer:
            for i, frame in enumerate(frames):
                writer.write(first if i == 0 else painter.compose(frame))
                if progress:
                    progress(i + 1, len(frames))
            codec = writer.codec
        seconds = time.perf_counter() - started
        result.update({"video": str(out), "frames": len(frames), "size": [width, height],
                       "fps": options.fps, "duration_s": len(frames) / options.fps, "codec": codec,
                       "seconds_per_frame": seconds / len(frames)})
    if sheet is not None:
        ok, png = cv2.imencode(".png", painter.sheet())
        if not ok:
            raise BigeError(f"{sheet}: OpenCV could not encode the contact sheet")
        atomic_write_bytes(sheet, png.tobytes())
        result["sheet"] = str(sheet)
    return result
