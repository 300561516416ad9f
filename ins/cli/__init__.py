"""Console entry points (one module per command). See pyproject.toml [project.scripts]."""
