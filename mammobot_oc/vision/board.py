"""The calibration checkerboard: squares, inner corners and their coordinates on the board (m)."""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["Checkerboard", "PAPER_BOARD"]


@dataclasses.dataclass(frozen=True)
class Checkerboard:
    """A checkerboard of ``squares_x`` by ``squares_y`` squares of side ``square_m`` (m).

    OpenCV's detectors look for the inner corners, ``(squares_x - 1, squares_y - 1)``; the board
    frame has its origin at the first inner corner, ``x`` along a row, ``y`` down the columns and
    ``z`` out of the back of the board. A board whose square counts differ in parity (10 x 7)
    has no 180 deg symmetry in its colours, but its corner grid does, so detectors can return the
    corners in either order: :func:`mammobot_oc.vision.calibration.normalize_corner_order` fixes it.
    """

    squares_x: int = 10
    squares_y: int = 7
    square_m: float = 0.010

    def __post_init__(self):
        for name in ("squares_x", "squares_y"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 3:
                raise ValueError(f"board {name} must be an integer >= 3, got {value!r}")
        if self.squares_x == self.squares_y:
            raise ValueError("board squares_x and squares_y must differ, or the corner order "
                             "is ambiguous by 90 deg")
        if not (0.0 < float(self.square_m) < 1.0):
            raise ValueError(f"board square_m must be in (0, 1) m, got {self.square_m!r}")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners per row and per column, as OpenCV's detectors take them."""
        return self.squares_x - 1, self.squares_y - 1

    @property
    def n_corners(self) -> int:
        return (self.squares_x - 1) * (self.squares_y - 1)

    @property
    def size_m(self) -> tuple[float, float]:
        """Size of the squared area (m): 0.1 x 0.07 for the paper's board."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def object_points(self) -> np.ndarray:
        """Inner-corner coordinates on the board (N x 3, m, z = 0), in detector order (row-major)."""
        nx, ny = self.pattern_size
        gx, gy = np.meshgrid(np.arange(nx), np.arange(ny))
        pts = np.zeros((nx * ny, 3), np.float32)
        pts[:, 0] = gx.ravel() * self.square_m
        pts[:, 1] = gy.ravel() * self.square_m
        return pts

    def to_dict(self) -> dict:
        return {"squares_x": self.squares_x, "squares_y": self.squares_y,
                "square_mm": float(self.square_m * 1e3)}

    @classmethod
    def from_dict(cls, data: dict) -> "Checkerboard":
        if not isinstance(data, dict):
            raise ValueError(f"board: expected a mapping, got {type(data).__name__}")
        unknown = sorted(set(data) - {"squares_x", "squares_y", "square_mm"})
        if unknown:
            raise ValueError(f"board: unknown key {unknown[0]!r}; known keys: squares_x, "
                             "squares_y, square_mm")
        return cls(int(data["squares_x"]), int(data["squares_y"]), float(data["square_mm"]) * 1e-3)


#: The paper's board (III-B): 100 x 70 mm of 10 mm squares.
PAPER_BOARD = Checkerboard(10, 7, 0.010)
