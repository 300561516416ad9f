"""The live warm-up (ins.live.warm_up_pipeline) must take every once-per-session path of the
navigator, else its first real use costs a 100-400 ms push in the field (numba cache load)."""
from ins.config import resolve_profile
from ins.live import warm_up_pipeline


def test_warm_up_reaches_every_stage():
    kinds = warm_up_pipeline(resolve_profile("adis16354", "imu"), resolve_profile("filter", "filter"),
                             resolve_profile("default", "mounting"), resolve_profile("lea-6t", "gnss"))
    # levelling, heading from the course (navigating), the NIS gate on the 200 m outlier (the
    # event-by-event update path), a ZUPT at the final stop and the output predictor
    # (ins/predictor.py, its kernel): each appears at least once
    for k in ("aligned", "heading", "nis_gate", "zupt", "predictor"):
        assert k in kinds, (k, sorted(set(kinds)))
    assert "cov_failure" not in kinds and kinds.count("aligned") == 1  # no restart of the alignment
