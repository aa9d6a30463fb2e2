"""Errors of the clip store, one class per thing a caller may want to handle differently."""

from __future__ import annotations


class StoreError(RuntimeError):
    """The store is missing, inconsistent, or asked for a version it does not have."""


class DataContractError(StoreError, ValueError):
    """Rows offered to a commit break the data contract (docs/conventions.md)."""


class IntegrityError(StoreError):
    """A data file does not match the sha256 its commit recorded (or is missing)."""
