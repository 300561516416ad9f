"""The navigation core: state layout, filter, aids, rest detection, alignment, navigator."""
