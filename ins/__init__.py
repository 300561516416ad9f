"""GPS/INS navigation core: data model, Earth model, alignment, mechanization, filter, noise analysis."""
from ins import kernel_cache as _kernel_cache

__version__ = "0.1.0"

# Before any module with numba kernels is imported: numba's cache keyed by the sources, so that a
# kernel compiled against an older version of a callee in another file is never loaded.
KERNEL_CACHE_DIR = _kernel_cache.configure()
