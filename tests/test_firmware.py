"""The bridge firmware, host-compiled, exactly as ``make -C drivers/firmware test`` runs it: the
framing/CRC code (adis_frame.c) on the shared vectors, and the sketch itself (adis_bridge.ino
with host stand-ins for the Arduino core) against a simulated ADIS16354."""
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FW = REPO / "drivers" / "firmware"
VECTORS = REPO / "tests" / "vectors" / "adis_frames.json"

pytestmark = pytest.mark.skipif(any(shutil.which(t) is None for t in ("gcc", "g++", "make")),
                                reason="gcc/g++/make not installed")


@pytest.fixture(scope="module")
def make_test(tmp_path_factory):
    # build into a temporary folder so the test leaves nothing in the checkout
    build = tmp_path_factory.mktemp("fw")
    r = subprocess.run(["make", "-C", str(FW), "test", "CC=gcc", "CXX=g++", f"BUILD={build}"],
                       capture_output=True, text=True, timeout=180)
    return build, r


def test_firmware_make_test(make_test):
    _, r = make_test
    assert r.returncode == 0, r.stdout + r.stderr
    line = [x for x in r.stdout.splitlines() if x.startswith("adis_frame:")][-1]
    # "adis_frame: N vectors, M checks, 0 failures": every vector of the JSON was read
    n_vectors = int(line.split()[1])
    n_json = sum(1 for x in VECTORS.read_text().splitlines() if '"kind": ' in x)
    assert n_vectors == n_json and line.endswith(" 0 failures")
    sketch = [x for x in r.stdout.splitlines() if x.startswith("adis_bridge sketch:")]
    assert sketch and sketch[-1].endswith(" 0 failures")


def test_firmware_detects_a_wrong_vector(make_test, tmp_path):
    """The C test can fail: a vector with one wrong expected count makes it exit non-zero."""
    build, r = make_test
    assert r.returncode == 0
    good = VECTORS.read_text()
    bad = good.replace('"crc_errors": 1', '"crc_errors": 2', 1)
    assert bad != good
    (tmp_path / "bad.json").write_text(bad)
    r2 = subprocess.run([str(build / "test_adis_frame"), str(tmp_path / "bad.json")], capture_output=True, text=True,
                        timeout=60)
    assert r2.returncode != 0 and "FAIL" in r2.stderr
