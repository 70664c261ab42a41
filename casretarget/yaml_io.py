"""Reading the YAML files casretarget is configured with (problems, robots, joint maps)."""

from __future__ import annotations

from pathlib import Path

import yaml

from casretarget.errors import ConfigError


def read_yaml(path: str | Path, what: str):
    """Parse a YAML file, with errors that name the file.

    Args:
        path: The file.
        what: What it is, for the message (e.g. ``"problem file"``).

    Raises:
        ConfigError: The file does not exist or is not valid YAML.
    """
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"{what} {p} does not exist")
    try:
        return yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{p}: invalid YAML: {e}") from None
