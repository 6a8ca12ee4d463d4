"""Frozen parameter dataclasses with units as field metadata, and their YAML I/O.

A parameter set is a frozen dataclass whose fields are declared with :func:`param`::

    @dataclasses.dataclass(frozen=True)
    class Sheath(ParamSet):
        r_s: float = param(2.5e-3, "m", "sheath radius", bounds=(0.0, 0.05), source="paper Table I")

Values are SI inside. YAML files write each value with its unit (``r_s: 2.5 mm``); loading converts,
checks the unit's dimension, the type and the bounds, and rejects unknown keys, naming the key and
the file. Nested parameter sets are fields whose type is another :class:`ParamSet`.
"""

from __future__ import annotations

import dataclasses
import math
import typing
import warnings
from pathlib import Path
from typing import Any, ClassVar

import yaml

from .units import UnitError, from_si, parse_quantity

__all__ = ["param", "ParamSet", "ParamError", "ParamWarning", "load_yaml_mapping"]


class ParamError(ValueError):
    """A parameter file or value that cannot be used: says what is wrong and where."""


class ParamWarning(UserWarning):
    """A parameter set that loads but is inconsistent (for example the paper's own Table I)."""


def param(default, unit: str, doc: str, *, bounds: tuple[float, float] | None = None,
          open_lower: bool = False, source: str = "", edge_unit: str | None = None):
    """A dataclass field carrying its SI ``unit``, a description, its bounds and its source.

    ``bounds`` are inclusive unless ``open_lower`` makes the lower one strict (a radius must be
    positive, not zero). ``edge_unit`` is the unit used when the value is written back to YAML
    (default: the SI unit), so saved files read like the paper (``0.6 mm``, not ``0.0006 m``).
    """
    meta = {"unit": unit, "doc": doc, "bounds": bounds, "open_lower": open_lower,
            "source": source, "edge_unit": edge_unit or unit}
    return dataclasses.field(default=default, metadata=meta)


def load_yaml_mapping(path: str | Path) -> dict:
    """Read a YAML file that must hold a mapping; errors name the file."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ParamError(f"{path}: cannot read: {exc.strerror or exc}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParamError(f"{path}: not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ParamError(f"{path}: expected a mapping of parameter names to values, "
                         f"got {type(data).__name__}")
    return data


def _is_paramset_type(tp) -> bool:
    return isinstance(tp, type) and issubclass(tp, ParamSet)


class ParamSet:
    """Mixin for frozen dataclasses of parameters: validation, YAML in and out, unit lookup."""

    #: A short name used in messages ("robot parameters").
    kind: ClassVar[str] = "parameters"

    def __post_init__(self):
        self._validate_fields(where=type(self).__name__)
        errors = self.check_consistency()
        if errors:
            raise ParamError(f"{type(self).__name__}: " + "; ".join(errors))

    # ----------------------------------------------------------------- validation
    def _validate_fields(self, where: str) -> None:
        hints = typing.get_type_hints(type(self))
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            tp = hints.get(f.name)
            if _is_paramset_type(tp):
                if not isinstance(value, tp):
                    raise ParamError(f"{where}.{f.name}: expected {tp.__name__}, got {value!r}")
                continue
            if "unit" not in f.metadata:
                continue
            if tp is bool:
                if not isinstance(value, bool):
                    raise ParamError(f"{where}.{f.name}: expected true/false, got {value!r}")
                continue
            if tp is int:
                if isinstance(value, bool) or not isinstance(value, int):
                    raise ParamError(f"{where}.{f.name}: expected an integer, got {value!r}")
            elif tp is str:
                if not isinstance(value, str):
                    raise ParamError(f"{where}.{f.name}: expected text, got {value!r}")
                continue
            elif isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ParamError(f"{where}.{f.name}: expected a number in {f.metadata['unit']}, "
                                 f"got {value!r}")
            if not math.isfinite(value):
                raise ParamError(f"{where}.{f.name}: must be finite, got {value!r}")
            bounds = f.metadata.get("bounds")
            if bounds is not None:
                lo, hi = bounds
                unit = f.metadata["unit"]
                too_low = value <= lo if f.metadata.get("open_lower") else value < lo
                if too_low or value > hi:
                    rel = ">" if f.metadata.get("open_lower") else ">="
                    raise ParamError(f"{where}.{f.name} = {value!r} {unit} is out of range: "
                                     f"it must be {rel} {lo!r} and <= {hi!r} {unit}")

    def check_consistency(self) -> list[str]:
        """Errors that involve several fields (override). An empty list means consistent."""
        return []

    def inconsistencies(self) -> list[str]:
        """Known inconsistencies that still allow use (override); reported as :class:`ParamWarning`."""
        return []

    # ----------------------------------------------------------------- metadata
    @classmethod
    def unit_of(cls, name: str) -> str:
        """SI unit of field ``name``."""
        for f in dataclasses.fields(cls):
            if f.name == name:
                return f.metadata.get("unit", "")
        raise KeyError(f"{cls.__name__} has no parameter {name!r}")

    @classmethod
    def describe(cls) -> list[dict]:
        """One row per field: name, SI unit, default, bounds, description, source."""
        rows = []
        for f in dataclasses.fields(cls):
            rows.append({"name": f.name, "unit": f.metadata.get("unit", ""),
                         "default": f.default if f.default is not dataclasses.MISSING else None,
                         "bounds": f.metadata.get("bounds"), "doc": f.metadata.get("doc", ""),
                         "source": f.metadata.get("source", "")})
        return rows

    # ----------------------------------------------------------------- I/O
    @classmethod
    def from_dict(cls, data: dict, *, source: str = "<dict>", warn: bool = True):
        """Build from a mapping of YAML-style values (with units); unknown keys are errors."""
        if not isinstance(data, dict):
            raise ParamError(f"{source}: {cls.__name__} expects a mapping, got {type(data).__name__}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - set(fields))
        if unknown:
            raise ParamError(f"{source}: unknown key {unknown[0]!r} for {cls.__name__}"
                             + (f" (also {unknown[1:]})" if len(unknown) > 1 else "")
                             + f"; known keys: {', '.join(fields)}")
        hints = typing.get_type_hints(cls)
        kwargs: dict[str, Any] = {}
        for name, raw in data.items():
            f, tp = fields[name], hints.get(name)
            where = f"{source}: {name}"
            if _is_paramset_type(tp):
                kwargs[name] = tp.from_dict(raw, source=f"{source}: {name}", warn=False)
                continue
            try:
                if tp in (bool, str):
                    kwargs[name] = raw
                elif tp is int:
                    kwargs[name] = raw if f.metadata.get("unit", "1") == "1" else int(
                        round(parse_quantity(raw, f.metadata["unit"])))
                else:
                    kwargs[name] = parse_quantity(raw, f.metadata.get("unit", "1"))
            except UnitError as exc:
                raise ParamError(f"{where}: {exc}") from None
        try:
            obj = cls(**kwargs)
        except ParamError as exc:
            raise ParamError(f"{source}: {exc}") from None
        if warn:
            for issue in obj.inconsistencies():
                warnings.warn(f"{source}: {issue}", ParamWarning, stacklevel=3)
        return obj

    @classmethod
    def from_yaml(cls, path: str | Path, *, section: str | None = None, warn: bool = True):
        """Load from a YAML file (optionally one top-level ``section`` of it)."""
        data = load_yaml_mapping(path)
        source = str(path)
        if section is not None:
            if section not in data:
                raise ParamError(f"{path}: no section {section!r} (sections: {sorted(data)})")
            data, source = data[section], f"{path}: {section}"
        return cls.from_dict(data, source=source, warn=warn)

    def to_dict(self) -> dict:
        """YAML-ready mapping, every value written with its edge unit."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, ParamSet):
                out[f.name] = value.to_dict()
            elif isinstance(value, (bool, str)) or "unit" not in f.metadata:
                out[f.name] = value
            elif f.metadata["unit"] == "1":
                out[f.name] = value
            else:
                unit = f.metadata["edge_unit"]
                shown = from_si(value, unit, f.metadata["unit"])
                out[f.name] = f"{float(f'{shown:.12g}'):.12g} {unit}"
        return out

    def to_yaml(self, path: str | Path | None = None) -> str:
        """Write to ``path`` (if given) and return the YAML text."""
        text = yaml.safe_dump(self.to_dict(), sort_keys=False)
        if path is not None:
            Path(path).write_text(text)
        return text

    def replace(self, **changes):
        """A copy with some fields changed (validated like a new set)."""
        return dataclasses.replace(self, **changes)
