"""Errors of training and of loading runs: one line each through the dpl CLI (exit code 2)."""

from __future__ import annotations

from dpl_data.errors import DplError


class TrainError(DplError):
    """Training was asked for something it cannot do: a model, dataset or option that does not fit."""


class RunError(DplError):
    """A run directory or checkpoint is missing, corrupt, of another model or of other shapes."""
