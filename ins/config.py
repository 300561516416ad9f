"""Device and filter profiles (TOML): loading, validation, unit conversion.

Every number in a profile carries its unit in its key name (``arw_deg_sqrt_h``, ``range_g``,
``lever_arm_b_m``); :data:`UNITS` maps each suffix to its SI factor and :meth:`Profile.si` returns
SI values. Loading validates against :data:`SCHEMAS`: an unknown key, a number without a unit
suffix, a value of the wrong form or a negative noise density raises :class:`ProfileError`
whose message names the file, the key and the expected form.

A profile file has top-level ``kind`` (imu | gnss | mounting | filter), ``name``, optional
``model``/``source``/``description``, and sections as below. Sections marked open in the schema
(``datasheet``, ``paper``) take any key that has a unit suffix: they are quoted figures, kept for
reports and comparison, not read by the filter.
"""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ins.earth import G0_MPS2

_D2R = math.pi / 180.0

#: Unit suffix → factor to SI. Longest suffix wins (``deg_h_sqrt_h`` before ``sqrt_h``...).
UNITS: dict[str, float] = {
    # plain
    "m": 1.0, "km": 1e3, "mm": 1e-3, "s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "h": 3600.0,
    "hz": 1.0, "mps": 1.0, "mps2": 1.0, "rad": 1.0, "rps": 1.0,
    "deg": _D2R, "dps": _D2R, "deg_per_mps2": _D2R, "g": G0_MPS2, "mg": 1e-3 * G0_MPS2, "ug": 1e-6 * G0_MPS2,
    "ppm": 1e-6, "pct": 1e-2, "c": 1.0, "v": 1.0, "mv": 1e-3, "baud": 1.0, "bytes": 1.0,
    # unitless counts, codes, probabilities
    "count": 1.0, "code": 1.0, "ratio": 1.0, "prob": 1.0, "bits": 1.0, "lsb": 1.0, "sigma": 1.0,
    # noise densities and random walks
    "deg_sqrt_h": _D2R / 60.0,  # ARW °/√h → rad/√s
    "rad_sqrt_s": 1.0,
    "dps_sqrt_hz": _D2R,  # °/s/√Hz → rad/s/√Hz ≡ rad/√s
    "rps_sqrt_hz": 1.0,
    "mps_sqrt_h": 1.0 / 60.0,  # VRW m/s/√h → m/s/√s
    "ms_sqrt_h": 1e-3 / 60.0,  # a random walk of time, ms/√h → s/√s
    "mps_sqrt_s": 1.0,
    "mps2_sqrt_hz": 1.0,
    "ug_sqrt_hz": 1e-6 * G0_MPS2,
    "mg_sqrt_hz": 1e-3 * G0_MPS2,
    "deg_h": _D2R / 3600.0,  # bias instability °/h → rad/s
    "deg_h_sqrt_h": _D2R / 3600.0 / 60.0,  # RRW °/h/√h → rad/s/√s
    "rps_sqrt_s": 1.0,
    "mps_h_sqrt_h": 1.0 / 3600.0 / 60.0,  # accel RRW m/s/h/√h → m/s²/√s
    "mps2_sqrt_s": 1.0,
    # PSDs of a platform's jerk (m²/s⁵) and angular acceleration (rad²/s³)
    "m2ps5": 1.0, "rad2ps3": 1.0,
    # scale factors of raw registers
    "dps_per_lsb": _D2R, "mg_per_lsb": 1e-3 * G0_MPS2, "c_per_lsb": 1.0, "mv_per_lsb": 1e-3,
}
_SUFFIXES = sorted(UNITS, key=len, reverse=True)


def unit_of(key: str) -> str | None:
    """The unit suffix of a key (``'arw_deg_sqrt_h'`` → ``'deg_sqrt_h'``), or None."""
    for suf in _SUFFIXES:
        if key.endswith("_" + suf) or key == suf:
            return suf
    return None


class ProfileError(ValueError):
    """A profile file that cannot be used; the message names file, key and expected form."""


@dataclass(frozen=True)
class Spec:
    """Expected form of one key. ``type``: number | str | bool | list | strlist."""

    type: str = "number"
    nonneg: bool = False
    length: tuple[int, ...] | None = None  # allowed lengths for lists / per-axis numbers
    per_axis: bool = False  # number or list of 3 numbers
    choices: tuple[str, ...] | None = None
    required: bool = False

    def describe(self) -> str:
        if self.type == "number":
            d = "a number" + (" or a list of 3 numbers (x, y, z)" if self.per_axis else "")
            return d + (" ≥ 0" if self.nonneg else "")
        if self.type == "list":
            n = "/".join(map(str, self.length)) if self.length else "any"
            return f"a list of {n} numbers" + (" ≥ 0" if self.nonneg else "")
        if self.type == "str" and self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return {"str": "a string", "bool": "true or false", "strlist": "a list of strings"}[self.type]


NUM = Spec()
NONNEG = Spec(nonneg=True)
AXIS_NONNEG = Spec(nonneg=True, per_axis=True)
STR = Spec("str")
BOOL = Spec("bool")
VEC3 = Spec("list", length=(3,))
LIST = Spec("list")
LIST_NONNEG = Spec("list", nonneg=True)
STRLIST = Spec("strlist")

_TOP = {"kind": Spec("str", choices=("imu", "gnss", "mounting", "filter"), required=True),
        "name": Spec("str", required=True), "model": STR, "source": STR, "description": STR}

# The noise model the filter and the simulator read (ins-allan writes this section as is).
NOISE_KEYS = {
    "source": STR, "method": STR, "created": STR, "sessions": STRLIST,
    "gyro_arw_deg_sqrt_h": AXIS_NONNEG,
    "gyro_bias_instability_deg_h": AXIS_NONNEG,
    "gyro_bias_corr_time_s": AXIS_NONNEG,
    "gyro_rrw_deg_h_sqrt_h": AXIS_NONNEG,
    "gyro_bias_turn_on_deg_h": AXIS_NONNEG,
    "gyro_quantization_deg": AXIS_NONNEG,
    "gyro_scale_factor_ppm": AXIS_NONNEG,
    "accel_vrw_mps_sqrt_h": AXIS_NONNEG,
    "accel_bias_instability_mg": AXIS_NONNEG,
    "accel_bias_corr_time_s": AXIS_NONNEG,
    "accel_rrw_mps_h_sqrt_h": AXIS_NONNEG,
    "accel_bias_turn_on_mg": AXIS_NONNEG,
    "accel_quantization_mps": AXIS_NONNEG,
    "accel_scale_factor_ppm": AXIS_NONNEG,
}

#: kind → section → key → Spec. ``"*open*"`` marks a section that takes any unit-suffixed key.
SCHEMAS: dict[str, dict[str, Any]] = {
    "imu": {
        "device": {"part_number": STR, "interface": STR, "bridge_protocol_version_count": NONNEG,
                   "baud": NONNEG, "axes": STR},
        "sampling": {"base_period_fast_ms": NONNEG, "base_period_slow_ms": NONNEG,
                     "default_rate_hz": NONNEG, "rate_hz": NONNEG, "smpl_prd_code": NONNEG,
                     "sens_avg_taps_count": NONNEG},
        "gyro": {"range_dps": NONNEG, "ranges_dps": LIST_NONNEG, "scale_dps_per_lsb": LIST_NONNEG,
                 "range_code": LIST_NONNEG, "bits_count": NONNEG, "saturation_margin_lsb": NONNEG},
        "accel": {"range_g": NONNEG, "scale_mg_per_lsb": NONNEG, "bits_count": NONNEG,
                  "saturation_margin_lsb": NONNEG},
        "temperature": {"scale_c_per_lsb": NONNEG, "offset_c": NUM, "bits_count": NONNEG},
        "supply": {"scale_mv_per_lsb": NONNEG, "nominal_v": NONNEG},
        "aux_adc": {"scale_mv_per_lsb": NONNEG},
        "noise": NOISE_KEYS,
        "magnetometer": {"present": BOOL, "declination_deg": NUM, "heading_sigma_deg": NONNEG},
        "datasheet": "*open*",
        "paper": "*open*",
    },
    "gnss": {
        "device": {"part_number": STR, "firmware": STR, "protocol_version_count": NONNEG,
                   "baud": NONNEG, "interface": STR},
        "rates": {"nav_rate_hz": NONNEG, "max_nav_rate_hz": NONNEG},
        "messages": {"enabled": STRLIST, "accepted": STRLIST},
        "accuracy": {"h_acc_floor_m": NONNEG, "v_acc_floor_m": NONNEG, "s_acc_floor_mps": NONNEG,
                     "max_h_acc_m": NONNEG, "max_v_acc_m": NONNEG, "min_num_sv_count": NONNEG,
                     "error_correlation_time_s": NONNEG, "white_sigma_m": NONNEG},
        "timing": {"velocity_lag_s": NUM, "latency_s": NUM},
        "datasheet": "*open*",
        # the standalone-error model of ins.sim.degrade (DegradeParams field names)
        "degrade": {k: NONNEG for k in ("rate_hz", "grid_tolerance_s", "sigma_gm_m", "tau_s", "white_m",
                                        "vertical_ratio", "sigma_vel_mps", "jump_rate_hz", "jump_size_m",
                                        "jump_duration_s", "h_acc_scale_ratio", "v_acc_scale_ratio",
                                        "s_acc_scale_ratio", "acc_wander_ratio", "acc_wander_tau_s")},
    },
    "mounting": {
        "platform": {"type": Spec("str", choices=("wheeled", "other"))},
        "imu": {"imu_to_body_rpy_deg": VEC3, "time_offset_s": NUM},
        "antenna": {"lever_arm_b_m": VEC3},
        "vehicle": {"body_to_vehicle_rpy_deg": VEC3, "pitch_gradient_deg_per_mps2": NUM, "nhc_point_b_m": VEC3},
    },
    "filter": {
        "init": {"pos_sigma_m": NONNEG, "vel_sigma_mps": NONNEG, "roll_pitch_sigma_deg": NONNEG,
                 "yaw_sigma_deg": NONNEG, "accel_bias_sigma_mg": NONNEG,
                 "gyro_bias_sigma_deg_h": NONNEG},
        "propagation": {"cov_step_s": NONNEG, "coning_sculling": BOOL, "rate_sampling_noise_ratio": NONNEG},
        "gnss": {"use_position": BOOL, "use_velocity": BOOL, "gate_prob": NONNEG,
                 "pos_sigma_floor_m": NONNEG, "vel_sigma_floor_mps": NONNEG,
                 "velocity_lag_s": NUM, "pos_sigma_scale_ratio": NONNEG,
                 "receiver_error_states": BOOL},
        "zupt": {"enabled": BOOL, "sigma_mps": NONNEG, "window_s": NONNEG,
                 "threshold_sigma": NONNEG, "zaru": BOOL, "max_speed_mps": NONNEG,
                 "zaru_sigma_floor_dps": NONNEG, "min_rest_s": NONNEG,
                 "max_horizontal_accel_floor_mps2": NONNEG, "diverged_after_s": NONNEG},
        "nhc": {"enabled": BOOL, "lateral_sigma_mps": NONNEG, "vertical_sigma_mps": NONNEG,
                "rate_hz": NONNEG, "min_speed_mps": NONNEG},
        "alignment": {"window_s": NONNEG, "block_s": NONNEG, "yaw_sigma_limit_deg": NONNEG,
                      "cog_min_speed_mps": NONNEG, "stationary_threshold_sigma": NONNEG,
                      "cog_sigma_limit_deg": NONNEG, "in_motion_after_s": NONNEG, "in_motion_window_s": NONNEG,
                      "in_motion_accel_mps2": NONNEG},
        "smoother": {"enabled": BOOL},
        "imu_gap": {"min_intervals_count": NONNEG, "jerk_psd_m2ps5": NONNEG, "angular_accel_psd_rad2ps3": NONNEG},
        "estimate": {"lever_arm": BOOL, "lever_arm_z": BOOL, "time_offset": BOOL, "lever_arm_sigma_m": NONNEG,
                     "time_offset_sigma_s": NONNEG, "time_offset_walk_ms_sqrt_h": NONNEG,
                     "open_after_yaw_sigma_deg": NONNEG},
    },
}


@dataclass
class Profile:
    """A validated profile: ``data`` is the parsed TOML, ``path`` where it came from."""

    kind: str
    name: str
    path: str
    data: dict = field(repr=False)

    def get(self, dotted: str, default: Any = None) -> Any:
        """Raw value at ``"section.key"`` (as written, edge units), or default."""
        node: Any = self.data
        for part in dotted.split("."):
            if not isinstance(node, dict) or part not in node:
                return default
            node = node[part]
        return node

    def si(self, dotted: str, default: Any = None) -> Any:
        """Value at ``"section.key"`` converted to SI by its unit suffix (float or ndarray)."""
        v = self.get(dotted, None)
        if v is None:
            return default
        u = unit_of(dotted.rsplit(".", 1)[-1])
        f = UNITS[u] if u else 1.0
        if isinstance(v, list):
            return np.asarray(v, dtype=float) * f
        return float(v) * f

    def axis(self, dotted: str, default: float | None = None) -> np.ndarray | None:
        """A per-axis value in SI as a (3,) array (a scalar applies to all three axes)."""
        v = self.si(dotted, None)
        if v is None:
            return None if default is None else np.full(3, float(default))
        return np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()

    def text(self) -> str:
        return Path(self.path).read_text() if Path(self.path).exists() else dumps_toml(self.data)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_value(file: str, key: str, v: Any, spec: Spec) -> None:
    where = f"{file}: key '{key}'"
    bad = f"{where} must be {spec.describe()}, got {v!r}"
    if spec.type == "str":
        if not isinstance(v, str):
            raise ProfileError(bad)
        if spec.choices and v not in spec.choices:
            raise ProfileError(bad)
        return
    if spec.type == "bool":
        if not isinstance(v, bool):
            raise ProfileError(bad)
        return
    if spec.type == "strlist":
        if not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
            raise ProfileError(bad)
        return
    leaf = key.rsplit(".", 1)[-1]
    if unit_of(leaf) is None:
        raise ProfileError(f"{where} is a number without a unit: name the unit in the key, "
                           f"e.g. '{leaf}_m', '{leaf}_s', '{leaf}_deg_sqrt_h' (known units: {', '.join(sorted(UNITS))})")
    if spec.type == "number":
        vals = v if (spec.per_axis and isinstance(v, list)) else [v]
        if spec.per_axis and isinstance(v, list) and len(v) != 3:
            raise ProfileError(bad)
    else:  # list
        if not isinstance(v, list):
            raise ProfileError(bad)
        if spec.length and len(v) not in spec.length:
            raise ProfileError(bad)
        vals = v
    for x in vals:
        if not _is_num(x) or not math.isfinite(float(x)):
            raise ProfileError(bad)
        if spec.nonneg and x < 0:
            raise ProfileError(f"{where} must not be negative (a noise density, range or time "
                               f"is ≥ 0), got {x!r}")


def validate(data: dict, file: str) -> None:
    """Raise :class:`ProfileError` on the first problem in a parsed profile."""
    for k, spec in _TOP.items():
        if spec.required and k not in data:
            raise ProfileError(f"{file}: missing top-level key '{k}' ({spec.describe()})")
    kind = data.get("kind")
    _check_value(file, "kind", kind, _TOP["kind"])
    schema = SCHEMAS[kind]
    for k, v in data.items():
        if k in _TOP:
            _check_value(file, k, v, _TOP[k])
            continue
        if k not in schema:
            allowed = sorted(set(_TOP) | set(schema))
            raise ProfileError(f"{file}: unknown key '{k}' for a {kind} profile; expected one of: {', '.join(allowed)}")
        sec = schema[k]
        if not isinstance(v, dict):
            raise ProfileError(f"{file}: '{k}' must be a table ([{k}]), got {v!r}")
        for kk, vv in v.items():
            dotted = f"{k}.{kk}"
            if sec == "*open*":
                if isinstance(vv, (str, bool)) or (isinstance(vv, list) and vv and isinstance(vv[0], str)):
                    continue
                spec = LIST if isinstance(vv, list) else NUM
            else:
                if kk not in sec:
                    raise ProfileError(f"{file}: unknown key '{dotted}' in a {kind} profile; "
                                       f"expected one of: {', '.join(sorted(sec))}")
                spec = sec[kk]
            _check_value(file, dotted, vv, spec)


def load_profile(path: str | Path, kind: str | None = None) -> Profile:
    """Read and validate a profile TOML. ``kind`` (if given) must match the file's ``kind``."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as e:
        raise ProfileError(f"{p}: cannot read profile ({e.strerror})") from None
    return loads_profile(raw.decode("utf-8", errors="replace"), str(p), kind)


def loads_profile(text: str, name: str = "<string>", kind: str | None = None) -> Profile:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ProfileError(f"{name}: not valid TOML: {e}") from None
    validate(data, name)
    if kind is not None and data["kind"] != kind:
        raise ProfileError(f"{name}: key 'kind' is '{data['kind']}', expected '{kind}'")
    prof = Profile(kind=data["kind"], name=data["name"], path=name, data=data)
    return prof


# --- where the bundled profiles live ------------------------------------------------------
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def with_values(profile: Profile, values: dict) -> Profile:
    """A copy of ``profile`` with ``{"section.key": value}`` set (validated as a file would be)."""
    data = copy.deepcopy(profile.data)
    for dotted, v in values.items():
        sec, key = dotted.split(".")
        data.setdefault(sec, {})[key] = v
    return loads_profile(dumps_toml(data), profile.path, profile.kind)


def config_path(rel: str) -> Path:
    """Path of a bundled profile, e.g. ``config_path('imu/adis16354.toml')``."""
    return CONFIG_DIR / rel


def resolve_profile(name_or_path: str, kind: str) -> Profile:
    """Load a profile given a path or a bundled name (``adis16354`` → config/imu/adis16354.toml)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        return load_profile(p, kind)
    sub = {"imu": "imu", "gnss": "gnss", "mounting": "mounting", "filter": ""}[kind]
    cand = CONFIG_DIR / sub / (name_or_path if name_or_path.endswith(".toml") else name_or_path + ".toml")
    if cand.exists():
        return load_profile(cand, kind)
    raise ProfileError(f"{name_or_path}: no such profile file, and no bundled {kind} profile of that name in {CONFIG_DIR / sub}")


# --- typed views the pipeline uses ---------------------------------------------------------
@dataclass
class NoiseModel:
    """IMU noise in SI, per axis (3,) arrays. Zero means 'absent'.

    - ``gyro_arw_rad_sqrt_s``  white rate noise N (rad/s/√Hz ≡ rad/√s)
    - ``gyro_bi_rps``          bias instability B (rad/s, IEEE-952 flicker floor coefficient)
    - ``gyro_bias_tau_s``      correlation time of the first-order Gauss–Markov bias model
    - ``gyro_rrw_rps_sqrt_s``  rate random walk K (rad/s/√s)
    - ``gyro_bias_sigma0_rps`` turn-on bias 1σ (initial filter σ)
    and the same for the accelerometers in m/s units.
    """

    gyro_arw_rad_sqrt_s: np.ndarray
    gyro_bi_rps: np.ndarray
    gyro_bias_tau_s: np.ndarray
    gyro_rrw_rps_sqrt_s: np.ndarray
    gyro_bias_sigma0_rps: np.ndarray
    accel_vrw_mps_sqrt_s: np.ndarray
    accel_bi_mps2: np.ndarray
    accel_bias_tau_s: np.ndarray
    accel_rrw_mps2_sqrt_s: np.ndarray
    accel_bias_sigma0_mps2: np.ndarray
    gyro_quant_rad: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_quant_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_sf_ratio: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_sf_ratio: np.ndarray = field(default_factory=lambda: np.zeros(3))
    source: str = ""


def noise_model(profile: Profile) -> NoiseModel:
    """The ``[noise]`` section of an IMU profile as a :class:`NoiseModel` (SI).

    A missing correlation time defaults to 1000 s (a slow Gauss–Markov bias); a missing
    turn-on bias to 3× the bias instability — both stated so a reader can see the assumption.
    """
    a = lambda k, d=0.0: profile.axis("noise." + k, d)  # noqa: E731
    g_bi = a("gyro_bias_instability_deg_h")
    a_bi = a("accel_bias_instability_mg")
    g0 = profile.axis("noise.gyro_bias_turn_on_deg_h")
    a0 = profile.axis("noise.accel_bias_turn_on_mg")
    return NoiseModel(
        gyro_arw_rad_sqrt_s=a("gyro_arw_deg_sqrt_h"),
        gyro_bi_rps=g_bi,
        gyro_bias_tau_s=a("gyro_bias_corr_time_s", 1000.0),
        gyro_rrw_rps_sqrt_s=a("gyro_rrw_deg_h_sqrt_h"),
        gyro_bias_sigma0_rps=g0 if g0 is not None else 3.0 * g_bi,
        accel_vrw_mps_sqrt_s=a("accel_vrw_mps_sqrt_h"),
        accel_bi_mps2=a_bi,
        accel_bias_tau_s=a("accel_bias_corr_time_s", 1000.0),
        accel_rrw_mps2_sqrt_s=a("accel_rrw_mps_h_sqrt_h"),
        accel_bias_sigma0_mps2=a0 if a0 is not None else 3.0 * a_bi,
        gyro_quant_rad=a("gyro_quantization_deg"),
        accel_quant_mps=a("accel_quantization_mps"),
        gyro_sf_ratio=a("gyro_scale_factor_ppm"),
        accel_sf_ratio=a("accel_scale_factor_ppm"),
        source=str(profile.get("noise.source", profile.path)),
    )


@dataclass
class Mounting:
    """Where the IMU and antenna sit. ``C_b_imu`` maps IMU-axis vectors into body (FRD) axes;
    ``C_v_b`` maps body into the vehicle frame used by the non-holonomic constraint."""

    C_b_imu: np.ndarray
    lever_arm_b_m: np.ndarray
    C_v_b: np.ndarray
    platform: str = "other"
    imu_time_offset_s: float = 0.0


def mounting(profile: Profile | None) -> Mounting:
    from ins.rotation import mounting_dcm

    if profile is None:
        return Mounting(np.eye(3), np.zeros(3), np.eye(3))
    return Mounting(
        C_b_imu=mounting_dcm(profile.get("imu.imu_to_body_rpy_deg", [0.0, 0.0, 0.0])),
        lever_arm_b_m=np.asarray(profile.get("antenna.lever_arm_b_m", [0.0, 0.0, 0.0]), dtype=float),
        C_v_b=mounting_dcm(profile.get("vehicle.body_to_vehicle_rpy_deg", [0.0, 0.0, 0.0])),
        platform=profile.get("platform.type", "other"),
        imu_time_offset_s=float(profile.get("imu.time_offset_s", 0.0)),
    )


def dumps_toml(data: dict) -> str:
    """Write a profile dict as TOML (flat sections of scalars, lists and strings only)."""

    def fmt(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
        if isinstance(v, (list, tuple, np.ndarray)):
            return "[" + ", ".join(fmt(x) for x in list(v)) + "]"
        if isinstance(v, (float, np.floating)):
            return repr(float(v))
        return str(v)

    lines = [f"{k} = {fmt(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines.append(f"\n[{k}]")
            lines += [f"{kk} = {fmt(vv)}" for kk, vv in v.items()]
    return "\n".join(lines) + "\n"
