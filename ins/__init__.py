"""GPS/INS navigation core: data model, Earth model, alignment, mechanization, filter, noise analysis."""
from ins import kernel_cache as _kernel_cache


def _version() -> str:
    """The installed distribution's version (pyproject.toml is its one source), or the
    checkout's fallback when the package runs from a tree that was never installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("ins-gnss")
    except PackageNotFoundError:
        return "0.1.0+unknown"


__version__ = _version()

# Before any module with numba kernels is imported: numba's cache keyed by the sources, so that a
# kernel compiled against an older version of a callee in another file is never loaded.
KERNEL_CACHE_DIR = _kernel_cache.configure()
