"""A synthetic clip with the marker, made from the real desk photo (../shared/data/desk).

No real clip with the marker exists, so the desk photo is re-photographed by a known,
smoothly moving virtual camera: every pixel of a frame is traced (through the lens
model) to the desk plane y = 0 of the photo's marker frame, and from there into the
photo (its camera as examples/desk/scene.toml has it: intrinsics, lens model, the pose
its ``camera.from_marker`` finds). On the desk plane
this is the exact plane-induced homography (in undistorted coordinates; the lens model
applied on both sides), so the marker moves as a real marker on the desk would; what
stands off the plane (the mug, the Buddha) is smeared onto it, which the tracker never
looks at. Noise is added per frame, and chosen frames have the marker covered (a patch
over half of it) or cut off (the frame ends across it).

Imported by the tests (``from clips import desk_clip``); run as a script to write a clip:
``python tests/clips.py OUT.mp4|OUT_FOLDER [--size 640x480] [--frames 48]``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DESK = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "desk"
DESK_PHOTO = DESK / "real_static_scene.png"
DESK_MARKER = DESK / "marker.png"
MARKER_SIZE_M = 0.1  # the size the desk example assumes (docs/marker.md)
# The photo's camera (intrinsics, lens model, pose from the marker) is the desk example's:
# the one place that says how the photo was taken (docs/desk.md).
DESK_SCENE = Path(__file__).resolve().parents[1] / "examples" / "desk" / "scene.toml"


@dataclass
class Clip:
    frames: list[np.ndarray]  # uint8 (H, W, 3) RGB
    world_to_camera: list[np.ndarray]  # the true pose of each frame
    K: np.ndarray
    distortion: np.ndarray
    covered: set[int] = field(default_factory=set)  # frames where the marker is hidden on purpose

    @property
    def size(self) -> tuple[int, int]:
        h, w = self.frames[0].shape[:2]
        return w, h

    def marker_centre_px(self, index: int) -> np.ndarray:
        """The marker centre (world origin) projected by frame ``index``'s true pose (distorted pixels)."""
        from deltafield.capture.marker import project_points

        return project_points(np.zeros((1, 3)), self.world_to_camera[index], self.K, self.distortion)[0]


def look_at(centre_world: np.ndarray, target_world: np.ndarray, roll_rad: float = 0.0) -> np.ndarray:
    """world_to_camera (OpenCV axes) of a camera at ``centre_world`` looking at
    ``target_world`` with world +y up, turned by ``roll_rad`` about its axis."""
    forward = target_world - centre_world
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    c, s = np.cos(roll_rad), np.sin(roll_rad)
    right, down = c * right + s * down, -s * right + c * down
    m = np.eye(4)
    m[:3, :3] = np.stack([right, down, forward])
    m[:3, 3] = -m[:3, :3] @ centre_world
    return m


def trajectory(photo_world_to_camera: np.ndarray, frames: int, aim_world: np.ndarray,
               fps: float = 30.0) -> list[np.ndarray]:
    """A smooth hand-held-like camera path around the photo's camera at ``fps``: a few
    centimetres sideways, up and in over seconds, the aim point circling ``aim_world``
    on the desk, a degree of roll."""
    centre0 = -photo_world_to_camera[:3, :3].T @ photo_world_to_camera[:3, 3]
    poses = []
    for i in range(frames):
        t = i / fps
        a = 2.0 * np.pi * t / 2.0  # one sway every 2 s
        centre = centre0 + np.array([0.05 * np.sin(a), 0.015 * np.sin(0.5 * a), -0.04 * t])
        target = aim_world + np.array([0.015 * np.cos(a), 0.0, 0.015 * np.sin(a)])
        poses.append(look_at(centre, target, roll_rad=np.radians(1.5) * np.sin(a)))
    return poses


def _photo_aim_world(world_to_camera: np.ndarray) -> np.ndarray:
    """Where the photo camera's optical axis meets the desk plane y = 0."""
    r, t = world_to_camera[:3, :3], world_to_camera[:3, 3]
    centre, axis = -r.T @ t, r[2]
    return centre + (-centre[1] / axis[1]) * axis


def plane_warp_maps(K_out, dist_out, size_out, world_to_camera_out, K_src, dist_src, world_to_camera_src):
    """cv2.remap maps (x, y) into the source photo for every output pixel, through
    the desk plane y = 0; pixels whose ray misses the plane get -1 (outside)."""
    import cv2

    w, h = size_out
    jj, ii = np.mgrid[0:h, 0:w].astype(np.float64)
    pts = np.stack([ii.ravel(), jj.ravel()], axis=-1)[:, None, :]
    normalized = cv2.undistortPoints(pts, K_out, dist_out).reshape(-1, 2)
    rays_cam = np.c_[normalized, np.ones(len(normalized))]
    r, t = world_to_camera_out[:3, :3], world_to_camera_out[:3, 3]
    centre = -r.T @ t
    rays_world = rays_cam @ r  # R^T applied to each row
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -centre[1] / rays_world[:, 1]
    hits = np.isfinite(s) & (s > 0)
    points = centre + np.where(hits, s, 0.0)[:, None] * rays_world
    rvec, _ = cv2.Rodrigues(world_to_camera_src[:3, :3])
    src, _ = cv2.projectPoints(points.reshape(-1, 1, 3), rvec, world_to_camera_src[:3, 3], K_src, dist_src)
    src = src.reshape(h, w, 2).astype(np.float32)
    src[~hits.reshape(h, w)] = -1.0
    return src[..., 0], src[..., 1]


def skip_without_desk_data() -> None:
    """Skip the calling test (or fixture) unless the desk clip's inputs are beside the checkout:
    its camera is the desk example's, which reads the desk photo, its marker and the bunny."""
    import pytest

    from helpers import DESK_DATA, SHARED

    for needed in (DESK_DATA / "real_static_scene.png", DESK_DATA / "marker.png",
                   SHARED / "data" / "models" / "stanford-bunny.obj"):
        if not needed.is_file():
            pytest.skip(f"{needed} is not beside the checkout (../shared)")


def assert_same_video(path, reference_path, frames: int) -> None:
    """Two MP4s decode to ``frames`` frames each, the same within H.264's error (mean
    difference under 1 of 255 per frame). x264 gave other bytes for the same frames in
    a few runs (the cause is not known), so the MP4 is compared decoded; the frames
    themselves are compared byte for byte where the tests have them."""
    import av

    def decoded(p):
        with av.open(str(p)) as container:
            return [f.to_ndarray(format="rgb24").astype(np.int16) for f in container.decode(video=0)]
    got, want = decoded(path), decoded(reference_path)
    assert len(got) == len(want) == frames
    assert max(np.abs(a - b).mean() for a, b in zip(got, want)) < 1.0


def desk_clip(frames: int = 16, size: tuple[int, int] = (320, 240), noise: float = 2.0, seed: int = 0,
              covered: tuple[int, ...] = (), cut_off: tuple[int, ...] = ()) -> Clip:
    """The clip: ``frames`` frames of ``size`` (a camera with the desk camera's focal
    length and lens model, principal point centred), Gaussian noise of ``noise`` 8-bit
    levels; in the frames of ``covered`` a grey patch hides the marker's left half, in
    those of ``cut_off`` the frame ends across the marker (everything right of its centre
    black)."""
    import cv2

    from deltafield.scene.loader import load_scene

    photo = cv2.imread(str(DESK_PHOTO), cv2.IMREAD_COLOR)[:, :, ::-1]
    desk_camera = load_scene(DESK_SCENE).camera
    K_src, dist, photo_pose = desk_camera.K, desk_camera.distortion, desk_camera.world_to_camera
    w, h = size
    K = K_src.copy()
    K[0, 2], K[1, 2] = (w - 1) / 2.0, (h - 1) / 2.0
    rng = np.random.default_rng(seed)
    # Aimed at the marker when the frame is half the photo's width or less (a narrow view
    # that keeps it in frame), where the photo looks when it is as wide as the photo (so
    # the frame stays inside the photo), in between otherwise.
    blend = float(np.clip((w - 0.5 * photo.shape[1]) / (0.5 * photo.shape[1]), 0.0, 1.0))
    out, poses = [], trajectory(photo_pose, frames, blend * _photo_aim_world(photo_pose))
    for i, pose in enumerate(poses):
        map_x, map_y = plane_warp_maps(K, dist, size, pose, K_src, dist, photo_pose)
        frame = cv2.remap(np.ascontiguousarray(photo), map_x, map_y, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
        frame += rng.normal(0.0, noise, frame.shape)
        frame = np.clip(np.rint(frame), 0, 255).astype(np.uint8)
        corners = _marker_corners_px(pose, K, dist)
        if i in covered:
            x0, x1 = int(corners[:, 0].min()) - 4, int(corners[:, 0].mean())
            y0, y1 = int(corners[:, 1].min()) - 4, int(corners[:, 1].max()) + 4
            frame[max(y0, 0):y1, max(x0, 0):x1] = (150, 140, 130)
        if i in cut_off:
            frame[:, int(corners[:, 0].mean()):] = 0
        out.append(frame)
    return Clip(out, poses, K, dist, set(covered) | set(cut_off))


def _marker_corners_px(pose, K, dist) -> np.ndarray:
    from deltafield.capture.marker import marker_corners_world, project_points

    return project_points(marker_corners_world(MARKER_SIZE_M), pose, K, dist)


def write_folder(clip: Clip, folder: Path, suffix: str = ".png") -> list[Path]:
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for i, frame in enumerate(clip.frames):
        path = folder / f"img_{i:04d}{suffix}"
        cv2.imwrite(str(path), np.ascontiguousarray(frame[:, :, ::-1]))
        paths.append(path)
    return paths


def write_video(clip: Clip, path: Path, fps: int = 30, codec: str = "libx264") -> Path:
    """The clip as a video file (near-lossless, so the tracker sees nearly the frames)."""
    import av

    with av.open(str(path), "w") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height = clip.size
        stream.pix_fmt = "yuv420p"
        stream.options = {"crf": "10"} if codec == "libx264" else {}
        for frame in clip.frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode())
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description="write the synthetic desk clip")
    parser.add_argument("out", help="a .mp4 file, or a folder for PNG frames")
    parser.add_argument("--size", default="640x480", help="WIDTHxHEIGHT (default 640x480)")
    parser.add_argument("--frames", type=int, default=48)
    parser.add_argument("--covered", default="", help="comma-separated frame numbers with the marker covered")
    args = parser.parse_args()
    w, h = (int(x) for x in args.size.split("x"))
    covered = tuple(int(x) for x in args.covered.split(",") if x)
    clip = desk_clip(args.frames, (w, h), covered=covered)
    out = Path(args.out)
    if out.suffix.lower() == ".mp4":
        write_video(clip, out)
    else:
        write_folder(clip, out)
    print(f"wrote {out}: {args.frames} frames {w}x{h}")


if __name__ == "__main__":
    main()
