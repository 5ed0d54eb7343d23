"""Typed errors shared across the companion: each carries what a user needs to fix the input."""

from __future__ import annotations


class BeelineError(Exception):
    """Base class of every error Beeline reports to a user (CLI exit code 2 unless noted)."""


class FenceFileError(BeelineError):
    """A fence, scenario or mission file that cannot be used: names the file, the feature and the problem."""

    def __init__(self, path: str, reason: str, feature: str | None = None) -> None:
        self.path = str(path)
        self.reason = reason
        self.feature = feature
        where = f"{self.path}: {feature}: " if feature else f"{self.path}: "
        super().__init__(where + reason)


class ConfigError(BeelineError):
    """A planner or CLI parameter out of its domain (NaN, negative sizes, bad weights ...)."""


class ScenarioError(BeelineError):
    """A planning problem that cannot be posed: start/goal inside an obstacle or outside the area."""
