"""The bundled drive with its RTK fixes degraded to LEA-6T grade (1 Hz, Gauss–Markov 1.8 m τ 120 s
plus 0.5 m white, hAcc as a u-blox 6 reports it: ``tools/degrade_gnss.py``), replayed with every
fix and measured against the withheld RTK (``tools/gnss_on_consistency.py``).

What a navigation engineer asks of a filter on standalone fixes: it does not make the error worse
than the fixes', it is not overconfident (|e_h| ≤ 3σ on ≥ 95 % of epochs), and it is not so
conservative that σ says nothing (σ ≤ 2× the RMS error). One 9-minute drive holds only ~4
correlation times of the receiver error, so one seed's RMS scatters about the model's by up to a
factor of two (seeds 0–4: fixes' RMS 1.8–4.8 m); the σ ratio is asserted pooled over five seeds.
Fused as white the fixes gave 23.5 % inside 3σ; read per axis as hAcc (instead of hAcc/√2) the
pooled ratio was 2.44, which the 2.0 bound catches.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SEEDS = (0, 1, 2, 3, 4)


def _tool(name):
    spec = importlib.util.spec_from_file_location(name, REPO / "tools" / f"{name}.py")
    m = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(m)
    return m


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from ins.replay import load_log, pipeline_config

    degrade, cons = _tool("degrade_gnss"), _tool("gnss_on_consistency")
    d = tmp_path_factory.mktemp("standalone")
    out = []
    for s in SEEDS:
        log = d / f"lea-{s}.mcap"
        assert degrade.main([str(REPO / "examples" / "drive-0708.mcap"), "--out", str(log), "--seed", str(s)]) == 0
        loaded = load_log(log)
        out.append(cons.consistency(loaded, pipeline_config(loaded.profiles, source=str(log))))
    return cons, out


def test_every_seed_beats_its_fixes_and_is_not_overconfident(runs):
    _, rs = runs
    for s, r in zip(SEEDS, rs):
        assert r["epochs"] > 1500, s  # the whole drive after the first minute, at the RTK's 4 Hz
        assert r["rms_m"] < r["fix_rms_m"], (s, r)
        assert r["inside_3sigma"] >= 0.95, (s, r)


def test_sigma_is_at_most_twice_the_error_pooled_over_seeds(runs):
    cons, rs = runs
    p = cons.pooled(rs)
    # ≥ 1: honest or conservative (below it, overconfident); ≤ 2: the bound
    assert 1.0 <= p["sigma_ratio"] <= 2.0, p
    assert p["inside_3sigma"] >= 0.98, p
