"""Stereo calibration from checkerboard image pairs (paper III-B), with view rejection.

Steps: find the board in both images of every pair (``findChessboardCorners`` + ``cornerSubPix``,
or the sector-based ``findChessboardCornersSB``), put the corners of the two views in the same
order (:func:`normalize_corner_order`), calibrate each camera alone (``calibrateCamera``), then
refine both cameras and the extrinsics jointly (``stereoCalibrateExtended`` with
``CALIB_USE_INTRINSIC_GUESS``; it also gives the per-view errors). Views whose reprojection error
stands out are dropped and the calibration repeated; every rejected view keeps its reason.
OpenCV overwrites the intrinsic arrays it is given, so it only ever gets copies.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Iterable

import cv2
import numpy as np

from .board import Checkerboard
from .camera import CameraModel, StereoCalibration
from .detection import check_image
from .sources import IMAGE_SUFFIXES, FrameSource

__all__ = ["CalibrationError", "BoardView", "CalibrationResult", "StereoCalibrator", "find_board",
           "normalize_corner_order", "load_calibration_pairs", "calibrate_folder",
           "capture_calibration_pairs"]

_SUBPIX_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 60, 1e-4)
_CALIB_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 200, 1e-12)


class CalibrationError(ValueError):
    """Calibration impossible: too few usable views (the message lists why views were rejected)."""


def find_board(image: np.ndarray, board: Checkerboard, detector: str = "classic",
               name: str = "image") -> tuple[np.ndarray | None, str]:
    """Inner corners (N x 2, px) of ``board`` in ``image``, or ``(None, reason)``.

    Raises ``ValueError`` for something that is not an 8-bit BGR or grey image, or is empty.
    """
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{name}: expected an image array, got {type(image).__name__}")
    if image.size == 0:
        raise ValueError(f"{name}: the image is empty (shape {image.shape})")
    if image.ndim == 3:
        check_image(image, None, name)
        grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    elif image.ndim == 2 and image.dtype == np.uint8:
        grey = image
    else:
        raise ValueError(f"{name}: expected an 8-bit BGR or grey image, got shape {image.shape} "
                         f"dtype {image.dtype}")
    if detector == "classic":
        flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
        found, corners = cv2.findChessboardCorners(grey, board.pattern_size, flags=flags)
        if found:
            # search window: a third of the smallest square side seen, so it never spans a
            # neighbouring corner
            c = corners.reshape(-1, 2)
            nx = board.pattern_size[0]
            side = min(np.min(np.linalg.norm(np.diff(c.reshape(-1, nx, 2), axis=1), axis=2)),
                       np.min(np.linalg.norm(np.diff(c.reshape(-1, nx, 2), axis=0), axis=2)))
            half = int(max(2, min(11, side / 3)))
            corners = cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), _SUBPIX_CRITERIA)
    elif detector == "sb":
        flags = cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
        found, corners = cv2.findChessboardCornersSB(grey, board.pattern_size, flags=flags)
    else:
        raise ValueError(f"unknown board detector {detector!r} (use 'classic' or 'sb')")
    if not found or corners is None:
        return None, f"no {board.pattern_size[0]}x{board.pattern_size[1]}-corner board found"
    return normalize_corner_order(corners.reshape(-1, 2).astype(np.float64), board), ""


def normalize_corner_order(corners: np.ndarray, board: Checkerboard,
                           reference: np.ndarray | None = None) -> np.ndarray:
    """Corners in a canonical order: the first row runs left to right in the image.

    The corner grid looks the same turned by 180 deg, so detectors may return it reversed (the
    SB detector often does, relative to the classic one). Reversing the list relabels corner
    ``(i, j)`` as ``(nx-1-i, ny-1-j)``, which is the same board turned in its plane. With a
    ``reference`` (the other view of a stereo pair), the order is made to agree with it instead:
    the two cameras see the board turned by far less than 90 deg relative to each other.
    """
    c = np.asarray(corners, float).reshape(-1, 2)
    if c.shape[0] != board.n_corners:
        raise ValueError(f"expected {board.n_corners} corners, got {c.shape[0]}")
    nx = board.pattern_size[0]
    row = c[nx - 1] - c[0]
    if reference is not None:
        ref = np.asarray(reference, float).reshape(-1, 2)
        ref_row = ref[nx - 1] - ref[0]
        ref_col = ref[-1] - ref[0]
        flip = row @ ref_row + (c[-1] - c[0]) @ ref_col < 0
    else:
        flip = row[0] < 0 if abs(row[0]) > 1e-6 * np.linalg.norm(row) else row[1] < 0
    return c[::-1].copy() if flip else c


@dataclasses.dataclass(frozen=True)
class BoardView:
    """One image pair of the board: its name and corners, or the reason it was rejected."""

    name: str
    left: np.ndarray | None
    right: np.ndarray | None
    reason: str = ""

    @property
    def ok(self) -> bool:
        return not self.reason


@dataclasses.dataclass(frozen=True)
class CalibrationResult:
    """A stereo calibration with how it was obtained.

    ``calibration`` carries the RMS and per-view errors; ``rejected`` the ``(name, reason)`` of
    every view left out; ``single_rms_px`` the two single-camera RMS before joint refinement.
    """

    calibration: StereoCalibration
    used: tuple[str, ...]
    rejected: tuple[tuple[str, str], ...]
    single_rms_px: tuple[float, float]

    @property
    def rms_px(self) -> float:
        return self.calibration.rms_px

    def summary(self) -> str:
        cal = self.calibration
        lines = [f"stereo calibration from {len(self.used)} views: RMS reprojection "
                 f"{cal.rms_px:.4f} px (single-camera {self.single_rms_px[0]:.4f} / "
                 f"{self.single_rms_px[1]:.4f} px)",
                 f"baseline {cal.baseline_m * 1e3:.3f} mm; focal left {cal.left.K[0, 0]:.2f} / "
                 f"{cal.left.K[1, 1]:.2f} px, right {cal.right.K[0, 0]:.2f} / "
                 f"{cal.right.K[1, 1]:.2f} px"]
        for (name, err) in zip(cal.views, cal.per_view_px):
            lines.append(f"  {name}: {err[0]:.4f} / {err[1]:.4f} px")
        for name, reason in self.rejected:
            lines.append(f"  rejected {name}: {reason}")
        return "\n".join(lines)


class StereoCalibrator:
    """Collects board views, then calibrates the pair.

    Parameters
    ----------
    board : Checkerboard
    detector : {"classic", "sb"}
        Corner detector (classic + sub-pixel is about 40 ms per 720p image; SB 130-300 ms).
    fix_k3 : bool
        Hold the sixth-order radial term at zero (webcam lenses rarely need it, and 18 views
        do not pin it down; freeing it trades focal-length accuracy for nothing).
    max_view_error_px : float
        A view whose error exceeds both this and ``outlier_factor`` times the median is dropped.
    min_views : int
        Fewer usable views than this is an error.
    """

    def __init__(self, board: Checkerboard, *, detector: str = "classic", fix_k3: bool = True,
                 max_view_error_px: float = 0.5, outlier_factor: float = 3.0, min_views: int = 6):
        if detector not in ("classic", "sb"):
            raise ValueError(f"unknown board detector {detector!r} (use 'classic' or 'sb')")
        if min_views < 3:
            raise ValueError(f"min_views must be at least 3, got {min_views}")
        self.board = board
        self.detector = detector
        self.fix_k3 = bool(fix_k3)
        self.max_view_error_px = float(max_view_error_px)
        self.outlier_factor = float(outlier_factor)
        self.min_views = int(min_views)
        self.views: list[BoardView] = []
        self.image_size: tuple[int, int] | None = None

    def add_pair(self, name: str, left, right) -> BoardView:
        """Detect the board in one pair; a view that cannot be used is kept with its reason."""
        view = self._detect(str(name), left, right)
        self.views.append(view)
        return view

    def _detect(self, name: str, left, right) -> BoardView:
        sizes = []
        for side, im in (("left", left), ("right", right)):
            if im is None:
                return BoardView(name, None, None, f"{side} image missing or unreadable")
            if not isinstance(im, np.ndarray) or im.size == 0:
                return BoardView(name, None, None, f"{side} image is empty")
            sizes.append((im.shape[1], im.shape[0]))
        if sizes[0] != sizes[1]:
            return BoardView(name, None, None, f"left is {sizes[0][0]}x{sizes[0][1]} but right "
                                               f"is {sizes[1][0]}x{sizes[1][1]}")
        if self.image_size is None:
            self.image_size = sizes[0]
        elif sizes[0] != self.image_size:
            return BoardView(name, None, None, f"wrong size {sizes[0][0]}x{sizes[0][1]}: the "
                                               f"other views are {self.image_size[0]}x"
                                               f"{self.image_size[1]}")
        corners = []
        for side, im in (("left", left), ("right", right)):
            try:
                c, reason = find_board(im, self.board, self.detector, f"{name} {side}")
            except ValueError as exc:
                return BoardView(name, None, None, str(exc))
            if c is None:
                return BoardView(name, None, None, f"{reason} in the {side} image")
            corners.append(c)
        right_c = normalize_corner_order(corners[1], self.board, reference=corners[0])
        return BoardView(name, corners[0], right_c)

    def _flags(self) -> int:
        return cv2.CALIB_FIX_K3 if self.fix_k3 else 0

    def calibrate(self) -> CalibrationResult:
        """Calibrate both cameras and their extrinsics from the usable views."""
        rejected = [(v.name, v.reason) for v in self.views if not v.ok]
        views = [v for v in self.views if v.ok]
        while True:
            if len(views) < self.min_views:
                why = "; ".join(f"{n}: {r}" for n, r in rejected) or "no views added"
                raise CalibrationError(f"calibration needs at least {self.min_views} usable "
                                       f"views, got {len(views)} ({why})")
            cal, single = self._solve(views)
            err = cal.per_view_px.max(axis=1)
            limit = max(self.max_view_error_px, self.outlier_factor * float(np.median(err)))
            bad = [i for i, e in enumerate(err) if e > limit]
            if not bad:
                return CalibrationResult(cal, tuple(v.name for v in views), tuple(rejected),
                                         single)
            worst = max(bad, key=lambda i: err[i])     # drop one at a time: errors are coupled
            rejected.append((views[worst].name, f"reprojection error {err[worst]:.3f} px over "
                                                f"the limit {limit:.3f} px"))
            views = views[:worst] + views[worst + 1:]

    def _solve(self, views: list[BoardView]) -> tuple[StereoCalibration, tuple[float, float]]:
        obj = [self.board.object_points() for _ in views]
        img_l = [v.left.astype(np.float32).reshape(-1, 1, 2) for v in views]
        img_r = [v.right.astype(np.float32).reshape(-1, 1, 2) for v in views]
        size = self.image_size
        flags = self._flags()
        rms_l, K1, d1, _, _ = cv2.calibrateCamera(obj, img_l, size, None, None, flags=flags,
                                                  criteria=_CALIB_CRITERIA)
        rms_r, K2, d2, _, _ = cv2.calibrateCamera(obj, img_r, size, None, None, flags=flags,
                                                  criteria=_CALIB_CRITERIA)
        out = cv2.stereoCalibrateExtended(
            obj, img_l, img_r, K1.copy(), d1.copy(), K2.copy(), d2.copy(), size,
            np.eye(3), np.zeros((3, 1)), flags=flags | cv2.CALIB_USE_INTRINSIC_GUESS,
            criteria=_CALIB_CRITERIA)
        rms, K1j, d1j, K2j, d2j, R, T = out[:7]
        per_view = np.asarray(out[11], float).reshape(-1, 2)
        left = CameraModel(K1j, np.ravel(d1j)[:5], size)
        right = CameraModel(K2j, np.ravel(d2j)[:5], size)
        cal = StereoCalibration(left, right, R, T, self.board, float(rms), per_view,
                                tuple(v.name for v in views))
        return cal, (float(rms_l), float(rms_r))


def load_calibration_pairs(folder: str | Path) -> list[tuple[str, np.ndarray | None,
                                                             np.ndarray | None]]:
    """Image pairs from a folder: ``left/`` + ``right/`` sub-folders, or ``left_*``/``right_*``.

    Pairs are matched by name (``left/007.png`` with ``right/007.png``, or ``left_007.png`` with
    ``right_007.png``); an unreadable file gives ``None`` (the calibrator rejects that view with
    the reason). A name without a partner is an error.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise OSError(f"{folder}: not a folder")

    def images(paths: Iterable[Path]) -> list[Path]:
        return sorted(p for p in paths if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES)

    if (folder / "left").is_dir() and (folder / "right").is_dir():
        left = {p.stem: p for p in images((folder / "left").iterdir())}
        right = {p.stem: p for p in images((folder / "right").iterdir())}
    else:
        files = images(folder.iterdir())
        left = {p.stem[5:]: p for p in files if p.stem.lower().startswith("left_")}
        right = {p.stem[6:]: p for p in files if p.stem.lower().startswith("right_")}
    if not left and not right:
        raise ValueError(f"{folder}: no calibration images (expected left/ and right/ folders, "
                         f"or files named left_<n> and right_<n> with {', '.join(IMAGE_SUFFIXES)})")
    unpaired = sorted(set(left) ^ set(right))
    if unpaired:
        side = "right" if unpaired[0] in left else "left"
        raise ValueError(f"{folder}: view {unpaired[0]!r} has no {side} image")
    out = []
    for name in sorted(left):
        out.append((name, cv2.imread(str(left[name]), cv2.IMREAD_COLOR),
                    cv2.imread(str(right[name]), cv2.IMREAD_COLOR)))
    return out


def calibrate_folder(folder: str | Path, board: Checkerboard, **options) -> CalibrationResult:
    """Calibrate from an image folder (see :func:`load_calibration_pairs`)."""
    calibrator = StereoCalibrator(board, **options)
    for name, left, right in load_calibration_pairs(folder):
        calibrator.add_pair(name, left, right)
    return calibrator.calibrate()


def capture_calibration_pairs(source: FrameSource, board: Checkerboard, n_views: int = 18, *,
                              every: int = 30, max_frames: int = 100000, detector: str = "classic",
                              progress=None) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Take pairs from a live source: every ``every``-th frame in which both views see the board.

    ``progress(n_found, n_views)`` is called after each accepted view. Stops after ``n_views``
    views or ``max_frames`` frames; the caller moves the board between views.
    """
    found: list[tuple[str, np.ndarray, np.ndarray]] = []
    since = every
    for count, frame in enumerate(source):
        if count >= max_frames or len(found) >= n_views:
            break
        since += 1
        if since < every or not frame.complete:
            continue
        cl, _ = find_board(frame.left, board, detector, "left")
        if cl is None:
            continue
        cr, _ = find_board(frame.right, board, detector, "right")
        if cr is None:
            continue
        found.append((f"view{len(found):03d}", frame.left.copy(), frame.right.copy()))
        since = 0
        if progress is not None:
            progress(len(found), n_views)
    return found
