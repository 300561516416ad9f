"""The navigation pipeline's historical entry points, kept for callers: the navigator lives in
:mod:`ins.nav` (see docs/architecture.md)."""
from ins.nav.feed import merge as _merge  # noqa: F401
from ins.nav.feed import run  # noqa: F401
from ins.nav.navigator import Navigator, PipelineConfig, PipelineOutput  # noqa: F401
from ins.nav.rest import moving_mean_rows as _moving_mean_rows  # noqa: F401
from ins.nav.rest import rest_reference as _rest_reference  # noqa: F401
