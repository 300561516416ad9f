"""`ins-calibrate`: the installation from a GNSS-on log — time offset, mounting, lever arm, NHC point.

    ins-calibrate LOG.mcap --out DIR [--platform wheeled|other] [--imu-profile P]
        [--filter-profile P] [--gnss-profile P] [--max-offset-s S] [--lever-z-m M] [--fit-lever-z]

Starts from nothing: the IMU's axes, clock and antenna are found from the data (the log's own
mounting profile is not used). Writes DIR/calibration.json (each quantity with its ``_sigma``
and a sentence on what the log did or did not excite) and DIR/mounting.toml, a mounting profile
that ``ins-import --mounting``, ``ins-replay --mounting`` and ``ins-run --mounting`` accept.
Method: docs/calibration.md. Exit 0 with a result, 1 when the log cannot calibrate (no motion,
no GNSS velocity or positions to compare with), 2 on bad input.
"""
from __future__ import annotations

import json
from pathlib import Path

from ins.cli.common import logger, parser, run_main
from ins.errors import InputError, NoResultError

OUTPUTS = ("calibration.json", "mounting.toml")


def _main(argv=None):
    p = parser("ins-calibrate", __doc__)
    p.add_argument("log", metavar="LOG.mcap")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--platform", choices=("wheeled", "other"),
                   help="wheeled: also fit the vehicle frame and NHC point (default: the log's mounting "
                        "profile's platform, else wheeled)")
    p.add_argument("--imu-profile", help="override the log's IMU profile")
    p.add_argument("--filter-profile", help="override the log's filter profile")
    p.add_argument("--gnss-profile", help="override the log's GNSS profile")
    p.add_argument("--max-offset-s", type=float, default=1.0, metavar="S",
                   help="search the IMU time offset within ±S seconds (default 1)")
    p.add_argument("--lever-z-m", type=float, default=0.0, metavar="M",
                   help="the antenna's height below the IMU (body z, m; negative: above), held fixed "
                        "unless --fit-lever-z (default 0)")
    p.add_argument("--fit-lever-z", action="store_true",
                   help="fit the vertical lever arm too (weakly observable in a car: docs/calibration.md)")
    a = p.parse_args(argv)
    if not (0.0 < a.max_offset_s <= 10.0):
        raise InputError(f"--max-offset-s: {a.max_offset_s!r} is not in (0, 10] s")
    if not (abs(a.lever_z_m) <= 10.0):
        raise InputError(f"--lever-z-m: {a.lever_z_m!r} is not a lever arm within ±10 m")
    from ins.calib.calibrate import calibrate, format_report, to_json
    from ins.cli.kernels import compile_notice
    from ins.cli.outputs import out_dir, staged_dir
    from ins.replay import load_log, pipeline_config

    out = Path(a.out)
    out_dir(out)
    loaded = load_log(a.log)
    cfg = pipeline_config(loaded.profiles, imu_profile=a.imu_profile, filter_profile=a.filter_profile,
                          gnss_profile=a.gnss_profile, source=a.log)
    mp = loaded.profiles.get("mounting")
    platform = a.platform or (mp.get("platform.type", "wheeled") if mp is not None else "wheeled")
    log = logger()
    try:
        with compile_notice():
            cal = calibrate(loaded.imu, loaded.fixes, imu_profile=cfg.imu_profile, filter_profile=cfg.filter_profile,
                            gnss_profile=cfg.gnss_profile, platform=platform, max_offset_s=a.max_offset_s,
                            log=log.info, lever_z_m=a.lever_z_m, fit_lever_z=a.fit_lever_z)
    except ValueError as e:
        raise NoResultError(f"{a.log}: cannot calibrate: {e}") from None
    with staged_dir(out, OUTPUTS) as stage:
        (stage / "calibration.json").write_text(json.dumps(to_json(cal, a.log), indent=2) + "\n")
        prof = cal.mounting_profile(name=f"{Path(a.log).stem}-calibrated", source=f"ins-calibrate {a.log}")
        (stage / "mounting.toml").write_text(_profile_text(prof, cal))
    print(format_report(cal))
    print(f"{a.log} → {out}/calibration.json, {out}/mounting.toml")
    return 0


def _profile_text(prof, cal) -> str:
    from ins.config import dumps_toml

    head = ("# written by ins-calibrate; σ's and observability in calibration.json beside this file.\n"
            "# The body frame is the vehicle frame: imu_to_body_rpy_deg is the whole IMU-to-vehicle rotation.\n")
    return head + dumps_toml(prof.data)


def main(argv=None) -> int:
    return run_main(_main, argv)


if __name__ == "__main__":
    raise SystemExit(main())
