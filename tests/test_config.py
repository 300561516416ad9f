"""Profile loading and validation: every bundled profile loads; each class of error is named."""
import numpy as np
import pytest

from ins.config import (CONFIG_DIR, ProfileError, load_profile, loads_profile, mounting, noise_model,
                        unit_of)

BASE = 'kind = "imu"\nname = "t"\n'


def test_all_bundled_profiles_load():
    files = sorted(CONFIG_DIR.rglob("*.toml"))
    assert len(files) >= 5
    for f in files:
        p = load_profile(f)
        assert p.name


def test_adis16354_noise_in_si():
    n = noise_model(load_profile(CONFIG_DIR / "imu/adis16354.toml"))
    # 5.93 °/√h = 5.93·(π/180)/60 rad/√s
    assert n.gyro_arw_rad_sqrt_s[0] == pytest.approx(5.93 * np.pi / 180 / 60, rel=1e-12)
    # 0.23 m/s/√h = 0.23/60 m/s/√s
    assert n.accel_vrw_mps_sqrt_s[0] == pytest.approx(0.23 / 60, rel=1e-12)


def test_drive_mounting_levels_gravity_axis():
    m = mounting(load_profile(CONFIG_DIR / "mounting/drive-0708.toml"))
    assert np.allclose(m.C_b_imu @ m.C_b_imu.T, np.eye(3), atol=1e-12)
    assert m.platform == "wheeled"


def test_unknown_key_is_named():
    with pytest.raises(ProfileError, match=r"<t>: unknown key 'noise.gyro_arw_typo_deg_sqrt_h'"):
        loads_profile(BASE + "[noise]\ngyro_arw_typo_deg_sqrt_h = 1.0\n", "<t>")


def test_unknown_section_is_named():
    with pytest.raises(ProfileError, match=r"unknown key 'nosie'"):
        loads_profile(BASE + "[nosie]\nx_m = 1\n", "<t>")


def test_missing_unit_is_named():
    with pytest.raises(ProfileError, match=r"key 'datasheet.arw' is a number without a unit"):
        loads_profile(BASE + "[datasheet]\narw = 4.2\n", "<t>")


def test_negative_noise_density_is_refused():
    with pytest.raises(ProfileError, match=r"key 'noise.gyro_arw_deg_sqrt_h' must not be negative"):
        loads_profile(BASE + "[noise]\ngyro_arw_deg_sqrt_h = [1.0, -2.0, 1.0]\n", "<t>")


def test_wrong_form_is_named():
    with pytest.raises(ProfileError, match=r"'antenna.lever_arm_b_m' must be a list of 3 numbers"):
        loads_profile('kind = "mounting"\nname = "m"\n[antenna]\nlever_arm_b_m = [1, 2]\n', "<t>")


def test_missing_kind_and_bad_toml():
    with pytest.raises(ProfileError, match=r"missing top-level key 'kind'"):
        loads_profile('name = "x"\n', "<t>")
    with pytest.raises(ProfileError, match=r"<t>: not valid TOML"):
        loads_profile('kind = \n', "<t>")


def test_unit_suffix_longest_match():
    assert unit_of("gyro_rrw_deg_h_sqrt_h") == "deg_h_sqrt_h"
    assert unit_of("gyro_bias_instability_deg_h") == "deg_h"
    assert unit_of("arw_deg_sqrt_h") == "deg_sqrt_h"
    assert unit_of("arw") is None
