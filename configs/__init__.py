"""The presets as package data: this folder is the package ``jaxnav.configs`` (pyproject.toml's package-dir), so a
wheel installs it as ``jaxnav/configs`` and ``jaxnav.training.presets`` finds it by ``importlib.resources``, the same
way from a clone. A regular package (this file), not a bare folder: see the note in pyproject.toml."""
