"""One error family for dpl: the CLI turns any `DplError` into one line and exit code 2."""

from __future__ import annotations


class DplError(Exception):
    """Root of every error dpl raises on purpose (bad input, bad state)."""


class SchemaError(DplError):
    """A stream has the wrong name, dtype, shape, length or holds NaN/Inf."""


class EpisodeFileError(DplError):
    """An episode file is missing, truncated, or not a dpl episode."""


class DatasetError(DplError):
    """A dataset directory or its manifest is missing, locked or inconsistent."""


class ConversionError(DplError):
    """A conversion was asked for something it cannot do (format, topic, file)."""


class SceneError(DplError):
    """A scene was asked for an unknown name, position, camera or perturbation."""


class DplWarning(UserWarning):
    """Something went wrong that loses nothing, e.g. a finished episode not yet in the manifest (run dpl repair)."""
