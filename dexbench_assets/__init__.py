"""dexbench asset pipeline: fetch, verify, process and cache the benchmark's object meshes."""

from .cache import cache_root, cache_status, cached_asset, entry_key, prepare, prepare_many, verify_cache
from .errors import AssetError, CacheWarning, ChecksumMismatchError, InvalidMeshError, MissingSourceError
from .source import asset_source, git_blob_sha1
from .spec import (
    DEFAULT_BASE_URL,
    PIPELINE_VERSION,
    UPSTREAM_COMMIT,
    UPSTREAM_REPO,
    MeshRequest,
    PipelineParams,
    PreparedAsset,
    load_manifest,
    request_for_object,
)

__all__ = [
    "AssetError",
    "CacheWarning",
    "ChecksumMismatchError",
    "DEFAULT_BASE_URL",
    "InvalidMeshError",
    "MeshRequest",
    "MissingSourceError",
    "PIPELINE_VERSION",
    "PipelineParams",
    "PreparedAsset",
    "UPSTREAM_COMMIT",
    "UPSTREAM_REPO",
    "asset_source",
    "cache_root",
    "cache_status",
    "cached_asset",
    "entry_key",
    "git_blob_sha1",
    "load_manifest",
    "prepare",
    "prepare_many",
    "request_for_object",
    "verify_cache",
]
