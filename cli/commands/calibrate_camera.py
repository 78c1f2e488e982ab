"""``twin calibrate-camera``: camera intrinsics from views of a ChArUco target, to a JSON file."""

from __future__ import annotations

import argparse
from typing import Iterator

import numpy as np

from cli.commands.common import int_in_range, positive_float
from twin.camera.charuco import MAX_VIEWS, MIN_VIEWS
from twin.camera.sim_target import MAX_FRAME_PX


def _squares(text: str) -> tuple[int, int]:
    try:
        cols, rows = (int_in_range(1, 1000)(v) for v in text.lower().split("x"))
    except (ValueError, argparse.ArgumentTypeError):
        raise argparse.ArgumentTypeError(f"expected COLUMNSxROWS such as 9x6, got {text!r}") from None
    if min(cols, rows) < 3:
        raise argparse.ArgumentTypeError(f"a ChArUco target needs at least 3x3 squares, got {text!r}")
    return cols, rows


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate-camera",
        help="calibrate the ball camera from views of a ChArUco target",
        description=(
            "Calibrate a camera from views of a ChArUco target and write the calibration file "
            "the ball tracker reads. With --source sim the twin renders the target in front of "
            "its own camera; with a device or a video, move the printed target through the view "
            "(near and far, tilted, into the corners)."
        ),
    )
    p.add_argument(
        "--source", required=True, metavar="sim|DEVICE|VIDEO",
        help="'sim' (the twin's camera), a camera device index (0), or a video file",
    )
    p.add_argument("--out", required=True, metavar="FILE", help="calibration file to write (JSON)")
    p.add_argument(
        "--camera", default="overhead", help="the twin's camera, for --source sim (default: overhead)"
    )
    p.add_argument("--views", type=int_in_range(MIN_VIEWS, MAX_VIEWS), default=12,
        help=f"views to calibrate from, {MIN_VIEWS}..{MAX_VIEWS} (default: 12)",)
    p.add_argument(
        "--stride", type=int_in_range(1, 10_000), default=10,
        help="look at every STRIDE-th frame of a device or video (default: 10)",
    )
    p.add_argument(
        "--max-frames", type=int_in_range(1, 1_000_000), default=3000, help="frames to read at most (default: 3000)"
    )
    p.add_argument("--squares", type=_squares, default=(9, 6), help="target squares COLSxROWS (default: 9x6)")
    p.add_argument("--square-m", type=positive_float, default=0.05, help="square side [m] (default: 0.05)")
    p.add_argument("--marker-m", type=positive_float, default=0.037, help="marker side [m] (default: 0.037)")
    for name, default in (("width", 640), ("height", 480)):
        p.add_argument(
            f"--{name}", type=int_in_range(1, MAX_FRAME_PX), default=default,
            help=f"frame {name} for --source sim [px] (default: {default})",
        )
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from twin.camera.charuco import CharucoTarget, calibrate
    from twin.camera.sources import SIM, VideoSource, parse_source
    from twin.outputs import check_output_file

    check_output_file(args.out, "Camera calibration")  # before the views are taken
    target = CharucoTarget(args.squares, args.square_m, args.marker_m)
    source = parse_source(args.source)
    if source == SIM:
        frames, expected_f = _sim_frames(args, target)
        calibration = calibrate(frames, target)
    else:
        expected_f = None
        with VideoSource(source) as video:
            frames = _sampled(video, args.stride, args.max_frames)
            calibration = calibrate(frames, target, max_views=args.views)
    path = calibration.save(args.out)
    fx, fy = calibration.focal_px
    cx, cy = calibration.camera_matrix[:2, 2]
    print(
        f"wrote {path}: {calibration.image_size[0]}x{calibration.image_size[1]} px, "
        f"f = ({fx:.1f}, {fy:.1f}) px, centre = ({cx:.1f}, {cy:.1f}) px, "
        f"RMS reprojection {calibration.rms_px:.3f} px"
    )
    if expected_f is not None:
        print(f"the camera's fovy implies f = {expected_f:.1f} px ({100 * (fx / expected_f - 1):+.2f} %)")
    return 0


def _sampled(video, stride: int, max_frames: int) -> Iterator[np.ndarray]:
    """Every ``stride``-th of the first ``max_frames`` frames of ``video``."""
    for i in range(max_frames):
        frame = video.read()
        if frame is None:
            return
        if i % stride == 0:
            yield frame


def _sim_frames(args: argparse.Namespace, target) -> tuple[list, float]:
    from twin.camera.calibration import CameraCalibration
    from twin.camera.sim_target import render_target_views
    from twin.errors import UnknownNameError
    from twin.scene import BOARDS, load_model

    model, _ = load_model(BOARDS[0])  # the cameras are the room's, the same in every scene
    names = [model.camera(i).name for i in range(model.ncam)]
    if args.camera not in names:
        raise UnknownNameError("camera", args.camera, names)
    fovy = float(model.cam_fovy[names.index(args.camera)])
    frames = render_target_views(fovy, args.width, args.height, target, n_views=args.views)
    return frames, CameraCalibration.from_fovy(fovy, args.width, args.height).focal_px[1]
