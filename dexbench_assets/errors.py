"""Exceptions raised by the asset pipeline."""

from __future__ import annotations


class AssetError(Exception):
    """Base class of every error the asset pipeline raises."""


class ChecksumMismatchError(AssetError):
    """A source mesh does not match its pinned upstream checksum."""


class MissingSourceError(AssetError):
    """A source mesh could not be found or fetched."""


class InvalidMeshError(AssetError):
    """A mesh file is unreadable, empty, degenerate or has no volume."""


class CacheWarning(UserWarning):
    """A cache entry was found corrupt or stale and is being rebuilt."""
