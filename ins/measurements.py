"""Aiding measurements under their historical module name, kept for callers: every aid is in
:mod:`ins.nav.aids`."""
from ins.nav.aids import *  # noqa: F401,F403
from ins.nav.aids import _floor  # noqa: F401
from ins.nav.aids import floor_cov as _floor_cov  # noqa: F401
from ins.nav.aids import pos_model as _pos_model  # noqa: F401
from ins.nav.aids import vel_model as _vel_model  # noqa: F401
