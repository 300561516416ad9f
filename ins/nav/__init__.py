"""Navigation core: state layout shared by the filter, the smoother and the tools."""
