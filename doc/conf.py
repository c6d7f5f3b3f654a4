# Copyright 2026 The twbmr_ros Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""Sphinx configuration of the twbmr_ros docs (rosdoc2 builds doc/ with it unchanged)."""

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '_ext'))
sys.path.insert(0, os.path.dirname(HERE))

project = 'twbmr_ros'
author = 'The twbmr_ros Authors'
copyright = '2026, The twbmr_ros Authors'  # noqa: A001
release = '0.1.0'

extensions = ['myst_parser', 'sphinx.ext.autodoc', 'sphinx.ext.autosummary',
              'sphinx.ext.napoleon', 'sphinx.ext.mathjax', 'twbmr_docs']
source_suffix = {'.rst': 'restructuredtext', '.md': 'markdown'}
exclude_patterns = ['_build']
templates_path = ['_templates']

# The API reference: one page per module, reached from each package's __all__.
autosummary_generate = True
autosummary_ignore_module_all = False
autosummary_imported_members = False
autodoc_default_options = {'members': True, 'show-inheritance': True}
autodoc_member_order = 'bysource'
autodoc_typehints = 'none'
napoleon_google_docstring = False
napoleon_numpy_docstring = True

myst_heading_anchors = 3
myst_enable_extensions = ['colon_fence']

html_theme = 'alabaster'

# Docstrings write absolute values as |pitch| and |x|: text, not substitutions.
rst_prolog = '\n'.join(f'.. |{name}| replace:: \\|{name}\\|' for name in ('pitch', 'x'))

# A name that several modules export (a package's __all__ re-exports what its modules define)
# is documented under each; napoleon's short references to it ("Raises ParameterError") are
# then ambiguous, which Sphinx warns about as ref.python.  A broken reference (a page, a
# picture, a MyST link) is another warning and still fails the build.
suppress_warnings = ['ref.python']
