"""Settings of the vision layer as frozen dataclasses, loaded from YAML with unknown keys refused.

Two groups: :class:`SyntheticRigConfig` (the virtual stereo rig: cameras with their intrinsics,
distortion and placement in the robot frame, the scene's appearance, the sensor's noise, blur and
illumination) and :class:`TrackerConfig` (thresholds, region of interest, consistency checks).
Lengths are SI inside; the YAML writes them with the unit in the key (``position_mm``,
``marker_length_mm``). Pixels (``_px``) and 8-bit grey levels are the image's own units.
The shipped defaults are ``mammobot_oc/vision/data/vision.yaml``.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import numpy as np

from ..params import ParamError, load_yaml_mapping
from .camera import CameraModel, VisionFileError, look_at

__all__ = ["VirtualCamera", "Appearance", "Imaging", "SyntheticRigConfig", "TrackerConfig",
           "VisionConfig", "load_vision_config", "DEFAULT_VISION_FILE"]

#: The shipped vision settings.
DEFAULT_VISION_FILE = resources.files("mammobot_oc.vision") / "data" / "vision.yaml"


def _take(data, source: str, required: tuple[str, ...], optional: tuple[str, ...] = ()) -> dict:
    """Check a YAML mapping's keys: unknown keys and missing required keys are errors."""
    if not isinstance(data, dict):
        raise VisionFileError(f"{source}: expected a mapping, got {type(data).__name__}")
    known = set(required) | set(optional)
    unknown = sorted(set(data) - known)
    if unknown:
        raise VisionFileError(f"{source}: unknown key {unknown[0]!r}; known keys: "
                              f"{', '.join(sorted(known))}")
    missing = [k for k in required if k not in data]
    if missing:
        raise VisionFileError(f"{source}: missing key {missing[0]!r}")
    return data


def _vector(value, n: int, where: str, *, lo: float = -np.inf, hi: float = np.inf) -> tuple:
    try:
        arr = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise VisionFileError(f"{where}: expected {n} numbers, got {value!r}") from None
    if arr.size != n or not np.all(np.isfinite(arr)):
        raise VisionFileError(f"{where}: expected {n} finite numbers, got {value!r}")
    if np.any(arr < lo) or np.any(arr > hi):
        raise VisionFileError(f"{where}: values must be in [{lo}, {hi}], got {value!r}")
    return tuple(float(v) for v in arr)


def _number(value, where: str, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise VisionFileError(f"{where}: expected a number, got {value!r}")
    if not lo <= value <= hi:
        raise VisionFileError(f"{where} = {value!r} is out of range [{lo}, {hi}]")
    return float(value)


@dataclasses.dataclass(frozen=True)
class VirtualCamera:
    """One virtual camera: intrinsics (px), distortion, and its placement in the robot frame (m)."""

    focal_px: tuple[float, float]
    principal_point_px: tuple[float, float]
    distortion: tuple[float, float, float, float, float]
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    image_down: tuple[float, float, float] = (0.0, -1.0, 0.0)

    def model(self, image_size: tuple[int, int]) -> CameraModel:
        fx, fy = self.focal_px
        cx, cy = self.principal_point_px
        return CameraModel.from_focal(fx, fy, cx, cy, self.distortion, image_size)

    def rotation(self) -> np.ndarray:
        """World (robot frame) to camera rotation ``R_cw``."""
        return look_at(np.array(self.position), np.array(self.look_at), np.array(self.image_down))

    @classmethod
    def from_dict(cls, data, source: str) -> "VirtualCamera":
        d = _take(data, source, ("focal_px", "principal_point_px", "distortion", "position_mm",
                                 "look_at_mm"), ("image_down",))
        return cls(_vector(d["focal_px"], 2, f"{source}: focal_px", lo=1.0),
                   _vector(d["principal_point_px"], 2, f"{source}: principal_point_px"),
                   _vector(d["distortion"], 5, f"{source}: distortion", lo=-2.0, hi=2.0),
                   tuple(v * 1e-3 for v in _vector(d["position_mm"], 3, f"{source}: position_mm")),
                   tuple(v * 1e-3 for v in _vector(d["look_at_mm"], 3, f"{source}: look_at_mm")),
                   _vector(d.get("image_down", (0.0, -1.0, 0.0)), 3, f"{source}: image_down"))


@dataclasses.dataclass(frozen=True)
class Appearance:
    """Colours (8-bit BGR) and optics of the rendered scene."""

    table_bgr: tuple[float, float, float] = (196.0, 203.0, 208.0)
    base_bgr: tuple[float, float, float] = (120.0, 118.0, 115.0)
    catheter_bgr: tuple[float, float, float] = (205.0, 208.0, 210.0)
    marker_bgr: tuple[float, float, float] = (28.0, 28.0, 30.0)
    #: Per-channel transmission of the coloured saline through the sheath's full diameter.
    sheath_transmission_bgr: tuple[float, float, float] = (0.85, 0.42, 0.22)
    #: Optical depth at the sheath's silhouette relative to its axis (wall and a thin fluid layer).
    sheath_edge_depth: float = 0.45
    ambient: float = 0.65
    table_z: float = -0.015

    @classmethod
    def from_dict(cls, data, source: str) -> "Appearance":
        keys = ("table_bgr", "base_bgr", "catheter_bgr", "marker_bgr", "sheath_transmission_bgr",
                "sheath_edge_depth", "ambient", "table_z_mm")
        d = _take(data, source, (), keys)
        kw = {}
        for k in ("table_bgr", "base_bgr", "catheter_bgr", "marker_bgr"):
            if k in d:
                kw[k] = _vector(d[k], 3, f"{source}: {k}", lo=0.0, hi=255.0)
        if "sheath_transmission_bgr" in d:
            kw["sheath_transmission_bgr"] = _vector(d["sheath_transmission_bgr"], 3,
                                                    f"{source}: sheath_transmission_bgr",
                                                    lo=0.01, hi=1.0)
        if "sheath_edge_depth" in d:
            kw["sheath_edge_depth"] = _number(d["sheath_edge_depth"], f"{source}: sheath_edge_depth",
                                              0.0, 1.0)
        if "ambient" in d:
            kw["ambient"] = _number(d["ambient"], f"{source}: ambient", 0.0, 1.0)
        if "table_z_mm" in d:
            kw["table_z"] = _number(d["table_z_mm"], f"{source}: table_z_mm", -1000, 1000) * 1e-3
        return cls(**kw)


@dataclasses.dataclass(frozen=True)
class Imaging:
    """Sensor and lighting: noise, optical blur and illumination changes drawn per frame."""

    noise_sigma: float = 2.0
    blur_sigma_px: tuple[float, float] = (0.5, 0.9)
    gain: tuple[float, float] = (0.85, 1.15)
    gradient: float = 0.12
    vignetting: float = 0.10

    @classmethod
    def from_dict(cls, data, source: str) -> "Imaging":
        d = _take(data, source, (), ("noise_sigma", "blur_sigma_px", "gain", "gradient",
                                     "vignetting"))
        kw = {}
        if "noise_sigma" in d:
            kw["noise_sigma"] = _number(d["noise_sigma"], f"{source}: noise_sigma", 0.0, 50.0)
        for k, lo, hi in (("blur_sigma_px", 0.0, 10.0), ("gain", 0.05, 5.0)):
            if k in d:
                v = _vector(d[k], 2, f"{source}: {k}", lo=lo, hi=hi)
                if v[0] > v[1]:
                    raise VisionFileError(f"{source}: {k}: expected [min, max], got {list(v)}")
                kw[k] = v
        for k in ("gradient", "vignetting"):
            if k in d:
                kw[k] = _number(d[k], f"{source}: {k}", 0.0, 0.9)
        return cls(**kw)


@dataclasses.dataclass(frozen=True)
class SyntheticRigConfig:
    """The virtual stereo rig: image size, two cameras, appearance and imaging."""

    image_size: tuple[int, int]
    left: VirtualCamera
    right: VirtualCamera
    appearance: Appearance = Appearance()
    imaging: Imaging = Imaging()

    @classmethod
    def from_dict(cls, data, source: str) -> "SyntheticRigConfig":
        d = _take(data, source, ("image_size", "left", "right"), ("appearance", "imaging"))
        size = _vector(d["image_size"], 2, f"{source}: image_size", lo=16, hi=10000)
        return cls((int(size[0]), int(size[1])),
                   VirtualCamera.from_dict(d["left"], f"{source}: left"),
                   VirtualCamera.from_dict(d["right"], f"{source}: right"),
                   Appearance.from_dict(d.get("appearance", {}), f"{source}: appearance"),
                   Imaging.from_dict(d.get("imaging", {}), f"{source}: imaging"))


@dataclasses.dataclass(frozen=True)
class TrackerConfig:
    """Detection and consistency settings of :class:`mammobot_oc.vision.tracker.StereoTracker`.

    Brightness is measured on ``marker_channel`` (0 blue, 1 green, 2 red): the channel the
    coloured saline transmits best, so that the tinted sheath never looks as dark as the marker.
    A pixel is dark below ``marker_threshold``, or below ``marker_relative_threshold`` times the
    local background level where that is lower (dim or uneven light).
    The sheath is found by hue and saturation (OpenCV HSV, hue 0-180). Areas are in pixels at
    the full image size; the tracker scales them with the image. The temporal gate rejects a tip
    that jumps farther than the robot can move since the last accepted frame (``gate_window``
    0 disables it).
    """

    marker_channel: int = 0
    marker_threshold: int = 72
    marker_relative_threshold: float = 0.45
    marker_length: float = 0.003
    marker_area_px: tuple[float, float] = (8.0, 2500.0)
    sheath_hue: tuple[int, int] = (95, 130)
    sheath_min_saturation: int = 70
    sheath_min_value: int = 12
    sheath_radius: float = 0.0025
    sheath_area_px: tuple[float, float] = (150.0, 400000.0)
    roi_px: int = 128
    epipolar_tolerance_px: float = 2.0
    min_confidence: float = 0.3
    reference_width: int = 1280
    #: Temporal gate: a tip may move at most this fast (m/s) plus ``gate_margin`` (m) from the
    #: last accepted position, if that is less than ``gate_window`` (s) old.
    max_tip_speed: float = 0.05
    gate_margin: float = 0.001
    gate_window: float = 0.5

    @classmethod
    def from_dict(cls, data, source: str) -> "TrackerConfig":
        keys = ("marker_channel", "marker_threshold", "marker_relative_threshold",
                "marker_length_mm", "marker_area_px",
                "sheath_hue", "sheath_min_saturation", "sheath_min_value", "sheath_radius_mm",
                "sheath_area_px", "roi_px", "epipolar_tolerance_px", "min_confidence",
                "reference_width", "max_tip_speed_mm_s", "gate_margin_mm", "gate_window_s")
        d = _take(data, source, (), keys)
        kw = {}
        ints = {"marker_channel": (0, 2), "marker_threshold": (1, 254),
                "sheath_min_saturation": (0, 255), "sheath_min_value": (0, 255),
                "roi_px": (16, 4096), "reference_width": (16, 10000)}
        for k, (lo, hi) in ints.items():
            if k in d:
                kw[k] = int(_number(d[k], f"{source}: {k}", lo, hi))
        for k in ("marker_area_px", "sheath_area_px"):
            if k in d:
                kw[k] = _vector(d[k], 2, f"{source}: {k}", lo=0.0)
        if "sheath_hue" in d:
            kw["sheath_hue"] = tuple(int(v) for v in _vector(d["sheath_hue"], 2,
                                                             f"{source}: sheath_hue", lo=0, hi=180))
        for k in ("marker_length_mm", "sheath_radius_mm"):
            if k in d:
                kw[k[:-3]] = _number(d[k], f"{source}: {k}", 0.0, 100.0) * 1e-3
        if "epipolar_tolerance_px" in d:
            kw["epipolar_tolerance_px"] = _number(d["epipolar_tolerance_px"],
                                                  f"{source}: epipolar_tolerance_px", 0.01, 100.0)
        if "min_confidence" in d:
            kw["min_confidence"] = _number(d["min_confidence"], f"{source}: min_confidence", 0, 1)
        if "marker_relative_threshold" in d:
            kw["marker_relative_threshold"] = _number(d["marker_relative_threshold"],
                                                      f"{source}: marker_relative_threshold",
                                                      0.01, 1.0)
        if "max_tip_speed_mm_s" in d:
            kw["max_tip_speed"] = _number(d["max_tip_speed_mm_s"], f"{source}: max_tip_speed_mm_s",
                                          0.0, 1e5) * 1e-3
        if "gate_margin_mm" in d:
            kw["gate_margin"] = _number(d["gate_margin_mm"], f"{source}: gate_margin_mm",
                                        0.0, 1e3) * 1e-3
        if "gate_window_s" in d:
            kw["gate_window"] = _number(d["gate_window_s"], f"{source}: gate_window_s", 0.0, 1e3)
        return cls(**kw)


@dataclasses.dataclass(frozen=True)
class VisionConfig:
    """Everything the vision layer is configured with: the synthetic rig and the tracker."""

    rig: SyntheticRigConfig
    tracker: TrackerConfig = TrackerConfig()


def load_vision_config(path: str | Path | None = None) -> VisionConfig:
    """Load vision settings from YAML (default: the shipped ``vision.yaml``)."""
    file = Path(path) if path is not None else Path(str(DEFAULT_VISION_FILE))
    try:
        data = load_yaml_mapping(file)
    except ParamError as exc:
        raise VisionFileError(str(exc)) from None
    source = str(file)
    d = _take(data, source, ("rig",), ("tracker",))
    return VisionConfig(SyntheticRigConfig.from_dict(d["rig"], f"{source}: rig"),
                        TrackerConfig.from_dict(d.get("tracker", {}), f"{source}: tracker"))
