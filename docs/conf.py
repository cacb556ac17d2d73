"""Sphinx configuration of the qg site: Markdown pages (MyST), the Furo theme, autodoc.

Built by ``python scripts/build_docs.py`` (warnings are errors). The reference pages are
generated from the code (``_ext/qg_docs.py``; the API pages by ``_ext/qg_api.py``), so the
build runs in the workspace's environment, where the qg packages and rclpy import.
"""

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
REPO = DOCS.parent
sys.path.insert(0, str(DOCS / '_ext'))
sys.path.insert(0, str(REPO / 'scripts'))      # circle_test, calibrate_friction: their parsers
# The packages' sources first: a docstring edited under src/ shows without a rebuild
# (qg_msgs, generated, comes from the workspace's install).
for package in sorted((REPO / 'src').glob('qg_*/qg_*')):
    if (package / '__init__.py').is_file():
        sys.path.insert(0, str(package.parent))

project = 'qg'
author = 'the qg project'
copyright = '2026, the qg project'

extensions = ['myst_parser', 'sphinx.ext.autodoc', 'qg_docs', 'qg_api']
source_suffix = {'.md': 'markdown', '.rst': 'restructuredtext'}
exclude_patterns = ['_build', 'results/data']
myst_enable_extensions = ['colon_fence', 'dollarmath']
myst_heading_anchors = 3

html_theme = 'furo'
html_title = 'qg: the inverse response of friction compensation, as a ROS 2 node graph'
html_static_path = []

autodoc_default_options = {'members': True, 'show-inheritance': True}
autodoc_member_order = 'bysource'
autodoc_typehints = 'description'
autodoc_preserve_defaults = True
