"""Shared building blocks.

Errors, array names, progress, provenance, mesh utilities, neighbourhoods, rays, files.
"""

from __future__ import annotations

