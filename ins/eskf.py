"""The error-state filter's kernels and layouts under their historical names, kept for callers:
:mod:`ins.nav.kernels` (the kernels), :mod:`ins.nav.layout` (the offsets), :mod:`ins.nav.filter`
(their one caller)."""
from ins.nav.kernels import *  # noqa: F401,F403
from ins.nav.kernels import _nhc_update, _sample, _zupt_update  # noqa: F401
from ins.nav.aids import floor_cov as _floor_cov  # noqa: F401
from ins.nav.layout import *  # noqa: F401,F403

# statistics counters under their former names
S_ZUPT, S_ZARU, S_NHC, S_NHC_REJ = ST_ZUPT, ST_ZARU, ST_NHC, ST_NHC_REJ  # noqa: F405
S_COV_REPAIR, S_COV_FAIL, S_ZUPT_REJ = ST_COV_REPAIR, ST_COV_FAIL, ST_ZUPT_REJ  # noqa: F405
