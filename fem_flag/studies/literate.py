"""The Parameters cell of the literate study scripts (``studies/*.py``): one way to override it."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from types import SimpleNamespace


def settings(values: Mapping, names: Iterable[str], overrides: Mapping) -> SimpleNamespace:
    """The parameters ``names`` read from ``values`` (a script's globals), with ``overrides``
    applied; an override that is not a parameter is an error (``TypeError`` naming it)."""
    names = list(names)
    unknown = set(overrides) - set(names)
    if unknown:
        raise TypeError(f"unknown parameters: {sorted(unknown)}")
    return SimpleNamespace(**{**{k: values[k] for k in names}, **overrides})
