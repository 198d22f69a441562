"""Sphinx configuration of the dexbench docs (furo theme, MyST Markdown pages).

Build (from the repository root; offline; warnings are errors)::

    python -m sphinx -W --keep-going -b html docs docs/_build/html
    DEXBENCH_DOCS_GALLERY=full python -m sphinx -W --keep-going -b html docs docs/_build/html   # all 114

Before any page is read, ``docs/_scripts/gen_pages.py`` writes the generated fragments and images into
``docs/_generated/`` (set ``DEXBENCH_DOCS_SKIP_GENERATE=1`` to reuse what is there).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS / "_scripts"))

import gen_pages  # noqa: E402

import dexbench  # noqa: E402

project = "dexbench"
author = "dexbench authors"
copyright = "dexbench authors (MIT)"  # noqa: A001
release = version = dexbench.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated", "_scripts", ".gitignore", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["colon_fence", "deflist"]
# No math: MathJax would come from a CDN and these docs build and read offline.
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"dexbench {release}"
html_static_path = ["_static"]
html_css_files = ["gallery.css"]

autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_preserve_defaults = True
napoleon_google_docstring = True
napoleon_numpy_docstring = False
# ``Attributes:`` sections as field lists, so dataclass fields are not described twice.
napoleon_use_ivar = True

if not os.environ.get("DEXBENCH_DOCS_SKIP_GENERATE"):
    gen_pages.generate()
