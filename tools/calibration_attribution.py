"""Which calibrated quantity moves a drive's outage drill: one at a time, each way.

    PYTHONPATH=. .venv/bin/python tools/calibration_attribution.py LOG.mcap CALIBRATED.toml
        [--reference config/mounting/drive-0708.toml] [--length 10,30,60] [--every 5] [--start 45]
        [--only tau,yaw] [--no-reverse] [--json OUT.json]

Both profiles are written in one form, the whole IMU-to-vehicle rotation R in
``imu_to_body_rpy_deg`` with ``body_to_vehicle_rpy_deg`` zero (what ins-calibrate writes), the
lever arm and NHC point in those axes. The rotation's difference R_cal·R_refᵀ is split into
vehicle-frame roll, pitch and yaw (passive Rx·Ry·Rz). Then, from the reference profile, each
quantity in turn (time offset, roll, pitch, yaw, lever arm, NHC point, pitch gradient) is set to
the calibrated value ("ref + q"), and from the calibrated profile each in turn is set back to
the reference's ("cal − q"). Each variant's dense drill (ins.outage.drill, the same as
ins-outage) gives the mean and max horizontal drift per outage length.

A study, not a test: each drill is ~30–60 CPU-s. The drill measures; it is not for choosing values.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from ins.calib.calibrate import rpy_of  # noqa: E402
from ins.config import dumps_toml, load_profile, mounting  # noqa: E402
from ins.rotation import mounting_dcm  # noqa: E402

QUANTITIES = ("tau", "roll", "pitch", "yaw", "lever", "nhc", "grad")


def folded(path) -> dict:
    """A mounting profile as (R IMU→vehicle, τ, lever arm and NHC point in vehicle axes, gradient)."""
    prof = load_profile(path, "mounting")
    m = mounting(prof)
    return {"R": m.C_v_b @ m.C_b_imu, "tau": m.imu_time_offset_s, "lever": m.C_v_b @ m.lever_arm_b_m,
            "nhc": m.C_v_b @ np.asarray(prof.get("vehicle.nhc_point_b_m", [0.0, 0.0, 0.0]), float),
            "grad": float(prof.get("vehicle.pitch_gradient_deg_per_mps2", 0.0)),
            "platform": m.platform}


def variant(ref: dict, cal: dict, take: set[str]) -> dict:
    """The reference with the quantities in ``take`` from the calibrated profile."""
    d = rpy_of(cal["R"] @ ref["R"].T)  # vehicle-frame roll, pitch, yaw of the difference
    part = [d[i] if q in take else 0.0 for i, q in enumerate(("roll", "pitch", "yaw"))]
    out = {"R": mounting_dcm(part) @ ref["R"], "platform": ref["platform"]}
    for q in ("tau", "lever", "nhc", "grad"):
        out[q] = cal[q] if q in take else ref[q]
    return out


def toml_of(v: dict, name: str) -> str:
    data = {"kind": "mounting", "name": name, "source": "tools/calibration_attribution.py",
            "platform": {"type": v["platform"]},
            "imu": {"imu_to_body_rpy_deg": [float(x) for x in rpy_of(v["R"])], "time_offset_s": float(v["tau"])},
            "antenna": {"lever_arm_b_m": [float(x) for x in v["lever"]]},
            "vehicle": {"body_to_vehicle_rpy_deg": [0.0, 0.0, 0.0], "pitch_gradient_deg_per_mps2": float(v["grad"]),
                        "nhc_point_b_m": [float(x) for x in v["nhc"]]}}
    return dumps_toml(data)


def drill_summary(loaded, mounting_path, lengths, every, start) -> dict:
    from ins import outage as O

    res = O.drill(loaded, lengths, every_s=every, start_s=start, cfg_kw={"mounting_profile": str(mounting_path)})
    return {k: (v["mean_horizontal_m"], v["max_horizontal_m"], v["windows"]) for k, v in res["summary"].items()}


def gnss_on_nis(loaded, mounting_path, skip_s: float = 100.0) -> dict:
    """Mean NIS of the accepted GNSS position, GNSS velocity and NHC updates of the GNSS-on run
    (the product filter, nothing withheld) after ``skip_s``, and the mean of each NHC axis'
    innovation (m/s): evidence about the installation that uses no outage. NIS per dof."""
    from ins.replay import feed, pipeline_config

    cfg = pipeline_config(loaded.profiles, mounting_profile=str(mounting_path), source=loaded.path)
    out = feed(cfg, loaded.imu, loaded.fixes)
    t_a = float(out.solution.t_s[0]) + skip_s
    res = {}
    for kind in ("gnss_pos", "gnss_vel", "nhc"):
        inn = [i for i in out.innovations if i.kind == kind and i.accepted and i.t_s > t_a]
        res[kind] = float(np.mean([i.nis / len(i.z) for i in inn])) if inn else float("nan")
        if kind == "nhc" and inn:
            res["nhc_mean_z"] = np.mean([i.z for i in inn], axis=0).round(4).tolist()
    return res


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("log")
    p.add_argument("calibrated", help="ins-calibrate's mounting.toml")
    p.add_argument("--reference", default=str(REPO / "config" / "mounting" / "drive-0708.toml"))
    p.add_argument("--length", default="10,30,60")
    p.add_argument("--every", type=float, default=5.0)
    p.add_argument("--start", type=float, default=45.0)
    p.add_argument("--only", default=",".join(QUANTITIES), help="comma-separated subset of " + ",".join(QUANTITIES))
    p.add_argument("--no-reverse", action="store_true", help="only reference + one quantity")
    p.add_argument("--no-ends", action="store_true", help="skip the two end profiles (already measured)")
    p.add_argument("--json", help="write the table as JSON here")
    p.add_argument("--nis", action="store_true",
                   help="instead of drills: mean NIS per dof of the GNSS-on run's updates (no outage)")
    a = p.parse_args(argv)
    from ins.replay import load_log

    lengths = [float(x) for x in a.length.split(",")]
    only = [q for q in a.only.split(",") if q]
    bad = set(only) - set(QUANTITIES)
    if bad:
        p.error(f"--only: unknown {sorted(bad)}")
    ref, cal = folded(a.reference), folded(a.calibrated)
    d = rpy_of(cal["R"] @ ref["R"].T)
    print(f"calibrated − reference: roll {d[0]:+.3f}°, pitch {d[1]:+.3f}°, yaw {d[2]:+.3f}° (vehicle frame); "
          f"τ {cal['tau'] - ref['tau']:+.4f} s; lever {np.round(cal['lever'] - ref['lever'], 4)} m; "
          f"NHC point {np.round(cal['nhc'] - ref['nhc'], 4)} m; gradient {cal['grad'] - ref['grad']:+.4f} °/(m/s²)")
    loaded = load_log(a.log)
    cases = []
    if not a.no_ends:
        cases += [("reference (as written)", Path(a.reference)), ("reference (folded)", variant(ref, cal, set())),
                  ("calibrated", variant(ref, cal, set(QUANTITIES)))]
    cases += [(f"ref + {q}", variant(ref, cal, {q})) for q in only]
    if not a.no_reverse:
        cases += [(f"cal − {q}", variant(ref, cal, set(QUANTITIES) - {q})) for q in only]
    table = {}
    keys = [f"{L:g}" for L in lengths]
    if a.nis:
        print(f"{'variant':<24}{'NIS pos':>9}{'NIS vel':>9}{'NIS nhc':>9}  mean NHC innovation (lat, vert) m/s")
    else:
        print(f"{'variant':<24}" + "".join(f"{'mean ' + k + ' s':>11}{'max ' + k + ' s':>11}" for k in keys))
    with tempfile.TemporaryDirectory() as td:
        for name, v in cases:
            path = v if isinstance(v, Path) else Path(td) / "m.toml"
            if not isinstance(v, Path):
                path.write_text(toml_of(v, name))
            t0 = time.process_time()
            if a.nis:
                r = table[name] = gnss_on_nis(loaded, path)
                print(f"{name:<24}{r['gnss_pos']:>9.4f}{r['gnss_vel']:>9.4f}{r['nhc']:>9.4f}  {r.get('nhc_mean_z')}"
                      f"   ({time.process_time() - t0:.0f} CPU-s)", flush=True)
                continue
            s = drill_summary(loaded, path, lengths, a.every, a.start)
            table[name] = s
            cells = []
            for k in s:
                cells += [f"{s[k][0]:>11.2f}", f"{s[k][1]:>11.2f}"]
            print(f"{name:<24}" + "".join(cells) + f"   ({time.process_time() - t0:.0f} CPU-s)", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"log": a.log, "calibrated": a.calibrated, "reference": a.reference,
                                            "every_s": a.every, "start_s": a.start, "table": table}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
