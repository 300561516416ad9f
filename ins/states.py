"""Named blocks of the 15-state error vector under their historical names (:mod:`ins.nav.layout`)."""
from ins.nav.layout import N_X as N_STATES  # noqa: F401
from ins.nav.layout import S_ATT as ATT  # noqa: F401
from ins.nav.layout import S_BA as BA  # noqa: F401
from ins.nav.layout import S_BG as BG  # noqa: F401
from ins.nav.layout import S_POS as POS  # noqa: F401
from ins.nav.layout import S_VEL as VEL  # noqa: F401
from ins.nav.layout import X_NAMES as NAMES  # noqa: F401
