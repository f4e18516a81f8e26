"""Sphinx configuration of the rotpend_ros documentation (rosdoc2 layout: doc/conf.py).

Build: ``make docs`` (``sphinx-build -W --keep-going -b html doc build/doc``).  Pages are
Markdown (MyST).  Two parts are generated at build time into ``doc/_generated`` (git-ignored):
the parameter table, from the schema of ``rotpend_ros.core`` (``_ext/rotpend_params.py``),
and the API stubs of every module of ``rotpend_ros.core`` (autosummary, recursive).
"""
import pathlib
import shutil
import sys

DOC = pathlib.Path(__file__).resolve().parent
# The API stubs are made anew each build: a module that moved leaves no stale stub behind.
shutil.rmtree(DOC / '_generated' / 'api', ignore_errors=True)
sys.path.insert(0, str(DOC.parent))  # rotpend_ros from this checkout
sys.path.insert(0, str(DOC / '_ext'))

project = 'rotpend_ros'
author = 'rotpend_ros contributors'
copyright = 'rotpend_ros contributors'

extensions = [
    'myst_parser',
    'sphinx.ext.autodoc',
    'sphinx.ext.autosummary',
    'sphinx.ext.napoleon',
    'rotpend_params',
]

source_suffix = {'.md': 'markdown', '.rst': 'restructuredtext'}
root_doc = 'index'
# The generated parameter table is included by parameters.md, not a page of its own.
exclude_patterns = ['_build', '_generated/parameters_table.md']
myst_enable_extensions = ['colon_fence', 'deflist']
myst_heading_anchors = 4

# rotpend_ros.core only: it never imports rclpy.  nodes/ and tools/ are described in prose.
autosummary_generate = True
autosummary_imported_members = False
# A package that re-exports its modules' names in __all__ (core/wire) would document each
# class twice (and cross-references would be ambiguous): each name on its defining module only.
autodoc_default_options = {'members': True, 'show-inheritance': True, 'ignore-module-all': True}
autodoc_member_order = 'bysource'
autodoc_typehints = 'description'
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False

html_theme = 'alabaster'
html_title = 'rotpend_ros'
