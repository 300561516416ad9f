"""Build examples/drive-0708.mcap from ../shared/data/drive-0708 (the bundled example log).

    PYTHONPATH=. .venv/bin/python tools/make_example.py [--shared DIR]

Runs `ins-import rtklib` with the bundled drive-0708 profiles (config/mounting/drive-0708,
config/imu/drive-0708-imu, config/gnss/drive-0708-rtk: 0.13 s velocity lag), the default filter
and the geoid separation, and copies the data's BSD-3 notice beside it. The bundled file uses zstd chunk
compression: uncompressed (crash-safe layout) the 9-minute, 100 Hz drive is 27 MB, compressed
5.2 MB; a converted file needs no crash safety. Prints the sizes.
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from ins.cli.importer import main as import_main  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shared", default=str(REPO.parent / "shared" / "data" / "drive-0708"))
    ap.add_argument("--out-dir", default=str(REPO / "examples"))
    a = ap.parse_args(argv)
    src, out = Path(a.shared), Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    log = out / "drive-0708.mcap"
    rc = import_main(["rtklib", "--imu", str(src / "imu_1934.csv"), "--imu-tag", str(src / "imu_1934.csv.tag"),
                      "--pos", str(src / "gnss_1934_sf.pos"), "--geoid-separation", "-21.39",
                      "--mounting", "drive-0708", "--imu-profile", "drive-0708-imu",
                      "--gnss-profile", "drive-0708-rtk", "--filter-profile", "filter",
                      "--compress", "--force", "--out", str(log)])
    if rc:
        return rc
    shutil.copyfile(src / "LICENSE.txt", out / "LICENSE-drive-0708.txt")
    print(f"{log}: {log.stat().st_size / 1e6:.2f} MB (zstd chunks)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
