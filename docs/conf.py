"""
Sphinx configuration of the quad_attitude_sim documentation: MyST Markdown pages.

Built locally by ``make docs`` (and with warnings as errors by the test suite), and on
docs.ros.org by rosdoc2, which reads ``rosdoc2.yaml`` at the repository root and runs this
project from a copy of docs/.
"""

import os
import re

project = 'quad_attitude_sim'
author = 'quad_attitude_sim maintainers'
copyright = 'quad_attitude_sim maintainers; Apache-2.0'

# The version is package.xml's where the repository is around (rosdoc2 sets it itself).
_PACKAGE_XML = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'package.xml')
if os.path.isfile(_PACKAGE_XML):
    with open(_PACKAGE_XML) as _f:
        release = re.search(r'<version>([^<]+)</version>', _f.read()).group(1)
    version = '.'.join(release.split('.')[:2])

extensions = ['myst_parser']
source_suffix = {'.md': 'markdown'}
root_doc = 'index'
exclude_patterns = ['_build']
# Equations as $...$ and $$...$$; links to a section of a page as page.md#its-title.
myst_enable_extensions = ['dollarmath']
myst_heading_anchors = 3

# The theme of docs.ros.org (rosdoc2 selects it too).
html_theme = 'sphinx_rtd_theme'
html_title = 'quad_attitude_sim'
html_show_sourcelink = False
# Long table cells wrap (the theme keeps them on one line otherwise).
html_static_path = ['_static']
html_css_files = ['custom.css']

linkcheck_timeout = 20
