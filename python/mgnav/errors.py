"""The exception hierarchy of MG-Nav. Every error the project raises on purpose derives from `MGNavError`;
errors about bad values also derive from `ValueError` so generic handlers keep working."""

from __future__ import annotations


class MGNavError(Exception):
    """Base class of every MG-Nav error."""


class InvalidInputError(MGNavError, ValueError):
    """An argument has the wrong shape, dtype, range or value (NaN, zero norm, id out of range...)."""


class NoPathError(MGNavError):
    """No path exists between two graph nodes (disconnected graph or blocked edges)."""


class GraphFileError(MGNavError):
    """A graph file is truncated, corrupted, of another version, or was built with another encoder."""


class ConfigError(MGNavError, ValueError):
    """A configuration value (variant, task, spacing, resolution...) is unknown or out of range."""


class SceneError(MGNavError):
    """A scene file does not parse, or a pose lies off the navigable space."""


class EpisodeError(MGNavError):
    """An episode file is missing or malformed, or an episode's goal cannot be reached."""


class CheckpointError(MGNavError):
    """A checkpoint is missing or does not match the configuration it is loaded into."""


class ResultsError(MGNavError):
    """A results folder belongs to another configuration, or is unreadable."""


__all__ = [
    "MGNavError",
    "InvalidInputError",
    "NoPathError",
    "GraphFileError",
    "ConfigError",
    "SceneError",
    "EpisodeError",
    "CheckpointError",
    "ResultsError",
]
