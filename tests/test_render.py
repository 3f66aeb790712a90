"""Overlay videos: a synthetic scene with a known camera, decoded back and checked pixel by pixel
against cv2.projectPoints; the camera pickle's restricted unpickler; the H.264 container."""

from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from bige.runtime.bundle import Bundle
from bige.runtime.camera import CameraError, camera_from_dict, load_camera
from bige.runtime.cli import main
from bige.runtime.kinematics import forward_kinematics
from bige.runtime.motion_io import read_motion, write_motion
from bige.runtime.render import ATHLETE, RenderOptions, build_tracks, render, rep_spans
from bige.runtime.video import VideoSource, mp4_video_codec

FPS = 30.0
SIZE = (640, 480)


def side_camera() -> dict:
    """A camera 4 m to the athlete's right (+Z), 1 m up, looking along -Z (OpenCap's keys)."""
    rotation = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])   # x right, y down, z forward
    centre_mm = np.array([0.0, 1000.0, 4000.0])
    return {"intrinsicMat": np.array([[700.0, 0, 320], [0, 700.0, 240], [0, 0, 1]]),
            "distortion": np.zeros((1, 5)), "imageSize": np.array([[SIZE[1]], [SIZE[0]]]),
            "rotation": rotation, "translation": (-rotation @ centre_mm).reshape(3, 1),
            "rotation_EulerAngles": np.zeros((3, 1))}


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One rep of a real squat, a grey background video covering it, and the camera as pickle."""
    from conftest import data_path

    root = tmp_path_factory.mktemp("scene")
    full = read_motion(data_path("trials/opencap-processing_squat/squats1_videoAndMocap.mot"))
    start, end = rep_spans(full)[0]
    motion = full.between(start - 0.1, end + 0.1)
    motion_file = write_motion(motion, root / "athlete.mot")
    video = root / "background.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), FPS, SIZE)
    for _ in range(int(motion.time[-1] * FPS) + 5):
        writer.write(np.full((SIZE[1], SIZE[0], 3), 90, np.uint8))
    writer.release()
    camera = root / "cameraIntrinsicsExtrinsics.pickle"
    camera.write_bytes(pickle.dumps(side_camera()))
    return {"root": root, "motion": motion, "motion_file": motion_file, "video": video, "camera": camera}


def read_frames(path: Path) -> tuple[list[np.ndarray], float]:
    capture = cv2.VideoCapture(str(path))
    fps = capture.get(cv2.CAP_PROP_FPS)
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    return frames, fps


def test_video_overlay_puts_the_skeleton_where_projectpoints_says(scene: dict, tmp_path: Path) -> None:
    bundle = Bundle.open()
    motion = scene["motion"]
    tracks = build_tracks([motion], ["athlete"], bundle.skeleton, bundle, "vasmed")
    out = tmp_path / "overlay.mp4"
    options = RenderOptions(views=(), fps=FPS)
    result = render(tracks, bundle.skeleton, out, None, options, VideoSource(scene["video"]),
                    load_camera(scene["camera"], placement="none"))

    frames, fps = read_frames(out)
    start, end = tracks[0].reps[0]
    expected = len(np.arange(start, end + 1e-9, 1 / FPS))
    assert len(frames) == result["frames"] == expected
    assert fps == pytest.approx(FPS)
    assert result["duration_s"] == pytest.approx(expected / FPS)
    panel_w = int(round(540 * SIZE[0] / SIZE[1] / 2)) * 2                # video panel at 540 px
    assert frames[0].shape == (540, panel_w + 300, 3)
    assert mp4_video_codec(out) == "avc1"

    # independent of the renderer: FK of the motion at each frame's time, cv2.projectPoints
    cam = side_camera()
    rvec, _ = cv2.Rodrigues(cam["rotation"])
    hits = total = 0
    for i in (0, len(frames) // 2, len(frames) - 1):
        t = start + i / FPS
        q = motion.at_times(np.array([t])).q
        joints = forward_kinematics(bundle.skeleton, q).joint_centers[0] * 1000.0
        pixels, _ = cv2.projectPoints(joints, rvec, cam["translation"], cam["intrinsicMat"],
                                      cam["distortion"])
        pixels = pixels.reshape(-1, 2) * (panel_w / SIZE[0])
        for x, y in pixels:
            if 3 <= x < panel_w - 3 and 3 <= y < 537:
                patch = frames[i][int(y) - 2 : int(y) + 3, int(x) - 2 : int(x) + 3]
                patch = patch.reshape(-1, 3).astype(float)
                total += 1
                hits += np.abs(patch - np.array(ATHLETE)).sum(axis=1).min() < 90
    assert total > 40
    assert hits / total > 0.9
    # and the background stays background away from the athlete
    assert np.abs(frames[0][10:40, 10:40].astype(float) - 90).mean() < 12


def test_views_sheet_and_alignment(scene: dict, tmp_path: Path) -> None:
    """Side and front views with a ghost target; the contact sheet has five key frames."""
    bundle = Bundle.open()
    target = scene["motion"].with_(q=scene["motion"].q * np.where(np.arange(33) < 6, 1.0, 1.1))
    tracks = build_tracks([scene["motion"], target], ["athlete", "target"], bundle.skeleton, bundle, "vasmed")
    assert tracks[1].ghost and not tracks[0].ghost
    # aligned displays: both stand at the origin with their ground at y = 0
    for track in tracks:
        assert abs(track.contacts[..., 1].min(axis=1).mean()) < 0.05
        first = int(round(track.frame_at(track.reps[0][0])))
        assert np.linalg.norm(track.joints[first, 0, [0, 2]]) < 0.01
    sheet = tmp_path / "sheet.png"
    result = render(tracks, bundle.skeleton, tmp_path / "v.mp4", sheet, RenderOptions(fps=FPS))
    image = cv2.imread(str(sheet))
    assert image.shape == (540 + 36, 5 * 420, 3)
    frames, _ = read_frames(tmp_path / "v.mp4")
    assert frames[0].shape[1] == 2 * 420 + 300 and len(frames) == result["frames"]
    assert result["seconds_per_frame"] > 0


def test_fallback_without_h264_encoder(scene: dict, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                       caplog: pytest.LogCaptureFixture) -> None:
    import bige.runtime.video as video

    monkeypatch.setattr(video, "_ffmpeg", lambda: None)
    bundle = Bundle.open()
    tracks = build_tracks([scene["motion"]], ["a"], bundle.skeleton, None, "vasmed")
    out = tmp_path / "fallback.mp4"
    with caplog.at_level("WARNING", logger="bige"):
        result = render(tracks, bundle.skeleton, out, None, RenderOptions(fps=FPS))
    assert result["codec"] == "mp4v" and mp4_video_codec(out) == "mp4v"
    assert "web browsers do not" in caplog.text


def test_failed_render_leaves_nothing(scene: dict, tmp_path: Path) -> None:
    bundle = Bundle.open()
    tracks = build_tracks([scene["motion"]], ["a"], bundle.skeleton, None, "vasmed")

    def boom(done: int, total: int) -> None:
        if done == 5:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        render(tracks, bundle.skeleton, tmp_path / "x.mp4", None, RenderOptions(fps=FPS), progress=boom)
    assert list(tmp_path.iterdir()) == []


class _Evil:
    def __reduce__(self):  # type: ignore[no-untyped-def]
        import os

        return (os.system, ("touch pwned",))


def test_malicious_pickle_is_refused(tmp_path: Path, scene: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    evil = tmp_path / "camera.pickle"
    evil.write_bytes(pickle.dumps({"intrinsicMat": _Evil()}))
    with pytest.raises(CameraError, match="refused to load posix.system|refused to load os.system"):
        load_camera(evil)
    assert not (tmp_path / "pwned").exists()

    result = CliRunner().invoke(main, ["render", str(scene["motion_file"]), "--video", str(scene["video"]),
                                       "--camera", str(evil), "--out", str(tmp_path / "o.mp4")])
    assert result.exit_code == 2
    assert "refused to load" in result.output and "Traceback" not in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert not (tmp_path / "o.mp4").exists() and not (tmp_path / "pwned").exists()


def test_camera_files(tmp_path: Path) -> None:
    from scipy.spatial.transform import Rotation

    data = side_camera()
    (tmp_path / "cam.json").write_text(json.dumps({k: np.asarray(v).tolist() for k, v in data.items()}))
    (tmp_path / "cam.pickle").write_bytes(pickle.dumps(data))
    a, b = load_camera(tmp_path / "cam.json", "none"), load_camera(tmp_path / "cam.pickle", "none")
    points = np.array([[0.1, 0.9, 0.2], [0.3, 0.1, -0.1]])
    assert np.allclose(a.project(points), b.project(points))
    assert a.size == SIZE
    # OpenCap's backWall placement: OpenSim = R_yz(90, 180) * checkerboard world
    wall = load_camera(tmp_path / "cam.pickle")
    expected = Rotation.from_euler("yz", [90, 180], degrees=True).as_matrix()
    assert np.allclose(wall.world_to_opensim, expected)
    assert np.allclose(load_camera(tmp_path / "cam.json", "ground").world_to_opensim,
                       Rotation.from_euler("xy", [90, 90], degrees=True).as_matrix())
    for broken, message in [({**data, "rotation": np.eye(3) * 2}, "not a rotation"),
                            ({k: v for k, v in data.items() if k != "translation"}, "no 'translation'"),
                            ({**data, "intrinsicMat": np.zeros(4)}, "intrinsicMat must be 3x3")]:
        with pytest.raises(CameraError, match=message):
            camera_from_dict(broken, tmp_path / "x.json")
    (tmp_path / "bad.pickle").write_bytes(b"not a pickle")
    with pytest.raises(CameraError, match="bad.pickle: not a readable camera pickle"):
        load_camera(tmp_path / "bad.pickle")


def test_render_cli(scene: dict, tmp_path: Path) -> None:
    runner = CliRunner()
    out, sheet = tmp_path / "r.mp4", tmp_path / "r.png"
    result = runner.invoke(main, ["render", str(scene["motion_file"]), str(scene["motion_file"]),
                                  "--slow", "0.5", "--out", str(out), "--sheet", str(sheet)])
    assert result.exit_code == 0, result.output
    assert "h264" in result.output and out.exists() and sheet.exists()
    frames, _ = read_frames(out)
    start, end = rep_spans(scene["motion"])[0]
    assert len(frames) == len(np.arange(start, end + 1e-9, 0.5 / FPS))   # half speed: twice the frames
    for args, message in [(["--out", str(tmp_path / "a.avi")], "name it .mp4"),
                          ([], "nothing to render"),
                          (["--video", str(scene["video"]), "--out", str(out)], "go together"),
                          (["--views", "top", "--out", str(out)], "unknown view")]:
        result = runner.invoke(main, ["render", str(scene["motion_file"]), *args])
        assert result.exit_code == 2 and message in result.output, result.output
