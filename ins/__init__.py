"""GPS/INS navigation core: data model, Earth model, alignment, mechanization, filter, noise analysis."""
__version__ = "0.1.0"
