"""Benchmark of the vision layer on 1280x720 pairs of the synthetic rig.

Measures, per stereo pair:

- tracking with ROI (detection of both markers in both views + checks + triangulation +
  registration), on a moving robot so that the ROI follows it;
- tracking in full frame (the tracker reset before every pair: re-acquisition cost);
- rendering (the synthetic rig's two views);
- a reference operation measured in the same run: full-frame threshold + ``moments`` of one
  channel of both images (the textbook way to centroid a dark marker, HARDWARE_NOTES: ~1.7 ms).

Prints median and p95 (ms) and the ratio to the 8.33 ms frame period of 120 fps (targets: at
most 1 ms per pair with ROI, 4 ms full frame). Run::

    .venv/bin/python benchmarks/bench_vision.py [--pairs 300] [--scale 1.0]
"""

from __future__ import annotations

import argparse
import sys
import time

import cv2
import numpy as np

from mammobot_oc.vision import (RobotShape, StereoTracker, SyntheticStereoRig, Tube,
                                arc_centreline, load_vision_config)

FRAME_PERIOD_MS = 1000.0 / 120.0


def moving_robot(n: int) -> list[RobotShape]:
    """A robot growing from 50 to 90 mm while bending and rolling, in ``n`` steps."""
    shapes = []
    for i in range(n):
        s = i / max(n - 1, 1)
        length = 0.05 + 0.04 * s
        curvature = 12.0 * np.sin(np.pi * s)
        roll = 0.3 * np.sin(2 * np.pi * s)
        shapes.append(RobotShape(Tube(arc_centreline(length, curvature, roll), 0.6e-3),
                                 Tube(arc_centreline(length - 0.003, curvature, roll), 2.5e-3),
                                 3e-3))
    return shapes


def stats(times_s: list[float]) -> tuple[float, float]:
    ms = np.asarray(times_s) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 95))


def line(name: str, times_s: list[float]) -> str:
    med, p95 = stats(times_s)
    return (f"{name:<44} median {med:7.3f} ms  p95 {p95:7.3f} ms  "
            f"= {med / FRAME_PERIOD_MS:6.3f} / {p95 / FRAME_PERIOD_MS:6.3f} of 8.33 ms")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=300, help="stereo pairs per measurement")
    ap.add_argument("--scale", type=float, default=1.0, help="resolution factor (1.0: 1280x720)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    config = load_vision_config()
    rig = SyntheticStereoRig(config.rig, seed=args.seed, scale=args.scale)
    tracker = StereoTracker(rig.true_calibration(), rig.true_registration(), config.tracker)
    shapes = moving_robot(args.pairs)
    w, h = rig.image_size
    print(f"vision benchmark: {args.pairs} pairs of {w}x{h}, OpenCV {cv2.__version__}, "
          f"{cv2.getNumThreads()} OpenCV threads", flush=True)

    rig.render(shapes[0])                      # builds the distortion maps and the table
    render_t, frames = [], []
    for i, shape in enumerate(shapes):
        t0 = time.perf_counter()
        frame = rig.render(shape, t=i / 120.0)
        render_t.append(time.perf_counter() - t0)
        frames.append(frame)
        if (i + 1) % 100 == 0:
            print(f"  rendered {i + 1}/{len(shapes)}", file=sys.stderr, flush=True)

    # ROI tracking: the moving robot, frame after frame
    tracker.reset()
    roi_t, valid, full_count = [], 0, 0
    for frame in frames:
        t0 = time.perf_counter()
        result = tracker.track_full(frame)
        roi_t.append(time.perf_counter() - t0)
        valid += result.observation.valid and result.observation.sheath_valid
        full_count += sum(d is not None and d.full_frame for d in result.marker + result.sheath)
    # full-frame: forget the ROI before every pair
    full_t, valid_full = [], 0
    for frame in frames:
        tracker.reset()
        t0 = time.perf_counter()
        obs = tracker.track(frame)
        full_t.append(time.perf_counter() - t0)
        valid_full += obs.valid and obs.sheath_valid
    # reference: full-frame threshold + moments of one channel, both images
    ref_t = []
    thr = config.tracker.marker_threshold
    for frame in frames:
        t0 = time.perf_counter()
        for image in (frame.left, frame.right):
            channel = cv2.extractChannel(image, config.tracker.marker_channel)
            _, mask = cv2.threshold(channel, thr, 255, cv2.THRESH_BINARY_INV)
            cv2.moments(mask, binaryImage=True)
        ref_t.append(time.perf_counter() - t0)

    errors = []
    tracker.reset()
    for frame, shape in zip(frames, shapes):
        obs = tracker.track(frame)
        if obs.valid:
            errors.append(np.linalg.norm(obs.catheter_tip - shape.catheter_tip))

    print(line("track both markers, ROI (per pair)", roi_t))
    print(line("track both markers, full frame (per pair)", full_t))
    print(line("render a pair (synthetic rig)", render_t))
    print(line("reference: threshold + moments, full frame", ref_t))
    roi_med, _ = stats(roi_t)
    full_med, _ = stats(full_t)
    ref_med, _ = stats(ref_t)
    print(f"ROI tracking / reference = {roi_med / ref_med:.3f}; full frame / reference = "
          f"{full_med / ref_med:.3f}")
    print(f"both tips valid: ROI {valid}/{len(frames)}, full frame {valid_full}/{len(frames)}; "
          f"full-frame searches during ROI tracking: {full_count} of {4 * len(frames)}")
    if errors:
        e = np.asarray(errors) * 1e3
        print(f"catheter-tip error (true calibration): median {np.median(e):.3f} mm, "
              f"p95 {np.percentile(e, 95):.3f} mm over {e.size} frames")
    print(f"targets: ROI <= 1 ms: {'met' if roi_med <= 1.0 else 'NOT met'} (median); "
          f"full frame <= 4 ms: {'met' if full_med <= 4.0 else 'NOT met'} (median)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
