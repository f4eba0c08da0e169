"""The evaluator's error: a bad option, run or dataset for `dpl eval`, one line through the CLI (exit code 2)."""

from __future__ import annotations

from dpl_data.errors import DplError


class EvalError(DplError):
    """An evaluation was asked for something it cannot do: a condition, baseline or dataset that does not fit."""
