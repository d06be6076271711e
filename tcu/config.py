"""Configuration: the TOML files in config/, a user file over them, then --set overrides.

Every key a user may set exists in the shipped defaults; an unknown key, a value of the
wrong type or outside its allowed range is a ``ConfigError`` whose one-line message names
the file (or --set) and the dotted key, and says what is accepted.
"""

from __future__ import annotations

import copy
import fnmatch
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

DEFAULT_FILES = ("powertrain.toml", "plant.toml", "tcu.toml")


class ConfigError(ValueError):
    """A one-line, user-facing configuration error."""


# (dotted-key pattern, minimum, maximum, minimum is exclusive). First match wins; numeric
# keys that match nothing must be finite and >= 0.
RANGES: tuple[tuple[str, float, float, bool], ...] = (
    ("road.grade_pct", -30.0, 30.0, False),
    ("vehicle.mass_kg", 300.0, 40000.0, False),
    ("vehicle.*_m", 0.0, 2.0, True),
    ("vehicle.*", 0.0, math.inf, True),
    ("plant.clutch.mu_scale*", 0.05, 2.0, False),
    ("plant.step_ms", 0.05, 5.0, False),
    ("plant.clutch.initial_temp_c", -40.0, 400.0, False),
    ("plant.clutch.housing_temp_c", -40.0, 200.0, False),
    ("tcu.cycle_ms", 1.0, 50.0, False),
    ("tcu.upshift.*_jerk_mps3", 0.0, 50.0, True),  # divides: a rate and a phase length
    ("tcu.downshift.*_jerk_mps3", 0.0, 50.0, True),
    ("tcu.upshift.torque_phase_start_s", 0.0, 0.5, True),
    ("tcu.upshift.torque_phase_end_s", 0.0, 0.5, True),
    ("tcu.upshift.spark_edge_s", 0.0, 0.15, True),
    ("tcu.upshift.open_lag_s", 0.0, 0.2, False),
    ("tcu.upshift.*_lead_s", 0.0, 0.2, False),  # spark, clutch and bump feed-forward leads
    ("tcu.upshift.spark_floor_fraction", 0.0, 1.0, False),
    ("tcu.upshift.closing_spark_share", 0.0, 1.0, False),
    ("tcu.downshift.sync_plateau_frac", 0.0, 1.0, False),
    ("tcu.downshift.select_*_s", 0.0, 0.5, False),
    ("tcu.schedule.kickdown_predict_min_rate_pct_s", 0.0, 5000.0, False),
    ("tcu.schedule.kickdown_predict_*_s", 0.0, 1.0, False),
    ("gearbox.*", 0.0, 20.0, True),
    ("engine.inertia_kgm2", 0.0, 5.0, True),
    ("driveline.*_kgm2", 0.0, 100.0, True),
    ("*offset*", -math.inf, math.inf, False),
    ("*_pct", 0.0, 100.0, False),
    ("tcu.*.min_*", -math.inf, math.inf, False),
    ("*_c", -40.0, 600.0, False),
    ("*_nm", -1000.0, 5000.0, False),
)


def default_config_dir() -> Path:
    return Path(str(resources.files("tcu") / "data"))


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: config file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from None


def _flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "a boolean (true/false)"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return f"a list of {len(v)} numbers" if v and not isinstance(v[0], str) else "a list"
    return type(v).__name__


def _coerce(key: str, new: Any, old: Any, origin: str) -> Any:
    """Check ``new`` against the default ``old``'s type; ints may stand for floats."""
    if isinstance(old, bool):
        if isinstance(new, bool):
            return new
    elif isinstance(old, float) and isinstance(new, (int, float)) and not isinstance(new, bool):
        return float(new)
    elif isinstance(old, int) and isinstance(new, int) and not isinstance(new, bool):
        return new
    elif isinstance(old, str) and isinstance(new, str):
        return new
    elif isinstance(old, list) and isinstance(new, list):
        if len(old) == len(new) or key.endswith(("_rpm", "_nm", "_kph", "_pct")):
            return [_coerce(key, n, old[0], origin) for n in new] if old else new
        raise ConfigError(f"{origin}: {key} must be {_type_name(old)}, got {len(new)} values")
    raise ConfigError(f"{origin}: {key} must be {_type_name(old)}, got {new!r}")


def _set_dotted(cfg: dict, key: str, value: Any) -> None:
    node = cfg
    parts = key.split(".")
    for p in parts[:-1]:
        node = node[p]
    node[parts[-1]] = value


def _merge(cfg: dict, flat_defaults: dict, overlay: dict, origin: str) -> None:
    for key, value in _flatten(overlay).items():
        if key not in flat_defaults:
            near = [k for k in flat_defaults if k.rsplit(".", 1)[-1] == key.rsplit(".", 1)[-1]]
            hint = f" (did you mean {near[0]}?)" if near else ""
            raise ConfigError(f"{origin}: unknown key {key}{hint}")
        _set_dotted(cfg, key, _coerce(key, value, flat_defaults[key], origin))


def parse_set_value(text: str) -> Any:
    """Parse the right side of KEY=VALUE as a TOML value; bare words are strings."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def validate(cfg: dict, origin: str = "configuration") -> None:
    for key, value in _flatten(cfg).items():
        values = value if isinstance(value, list) else [value]
        for v in values:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                continue
            lo, hi, exclusive = 0.0, math.inf, False
            for pattern, p_lo, p_hi, p_excl in RANGES:
                if fnmatch.fnmatchcase(key, pattern):
                    lo, hi, exclusive = p_lo, p_hi, p_excl
                    break
            bad = not math.isfinite(v) or v > hi or (v <= lo if exclusive else v < lo)
            if bad:
                low = f"> {lo:g}" if exclusive else f">= {lo:g}"
                allowed = f"{low} and <= {hi:g}" if math.isfinite(hi) else low
                raise ConfigError(f"{origin}: {key} = {v!r} is out of range (allowed: {allowed})")


def load_config(
    config_file: str | Path | None = None,
    overrides: list[str] | None = None,
    config_dir: Path | None = None,
) -> dict:
    """Defaults, then ``config_file`` (any subset of keys), then ``KEY=VALUE`` overrides."""
    base = config_dir or default_config_dir()
    cfg: dict = {}
    for name in DEFAULT_FILES:
        for k, v in _read_toml(base / name).items():
            if k in cfg and isinstance(v, dict):
                cfg[k].update(v)
            else:
                cfg[k] = v
    flat_defaults = _flatten(copy.deepcopy(cfg))
    if config_file:
        path = Path(config_file)
        _merge(cfg, flat_defaults, _read_toml(path), str(path))
        validate(cfg, str(path))
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"--set {item}: expected KEY=VALUE, e.g. vehicle.mass_kg=1900")
        key, text = item.split("=", 1)
        key = key.strip()
        if key not in flat_defaults:
            tables = sorted({k.split(".")[0] for k in flat_defaults})
            raise ConfigError(
                f"--set {key}: unknown key (keys are dotted paths under {', '.join(tables)};"
                " `tcu config` lists them)"
            )
        _set_dotted(
            cfg,
            key,
            _coerce(key, parse_set_value(text.strip()), flat_defaults[key], f"--set {key}"),
        )
        validate(cfg, f"--set {key}")
    validate(cfg)
    return cfg


def flat_items(cfg: dict) -> dict[str, Any]:
    return _flatten(cfg)
