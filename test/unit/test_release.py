"""The release metadata: package.xml, setup.py and CHANGELOG.rst agree, as bloom reads them."""

import ast
import os
import re

from catkin_pkg.changelog import get_changelog_from_path
from catkin_pkg.package import parse_package

PACKAGE = 'quad_attitude_sim'
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# A version section of a catkin changelog: '0.4.0 (2026-12-18)' over a line of dashes.
SECTION = re.compile(r'^(\d+\.\d+\.\d+) \((\d{4}-\d{2}-\d{2})\)\n-+$', re.MULTILINE)


def setup_py_version():
    with open(os.path.join(ROOT, 'setup.py')) as f:
        tree = ast.parse(f.read())
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'setup':
            return next(ast.literal_eval(k.value) for k in node.keywords if k.arg == 'version')
    raise AssertionError('setup.py calls no setup()')


def sections():
    """Return [(version, date)] of CHANGELOG.rst in file order, newest first."""
    with open(os.path.join(ROOT, 'CHANGELOG.rst')) as f:
        return SECTION.findall(f.read())


def test_package_xml_and_setup_py_carry_one_version():
    package = parse_package(os.path.join(ROOT, 'package.xml'))
    package.validate()
    assert package.name == PACKAGE
    assert package.version == setup_py_version()


def test_the_changelogs_top_section_is_that_version():
    version = parse_package(os.path.join(ROOT, 'package.xml')).version
    assert sections()[0][0] == version


def test_catkin_pkg_reads_one_dated_section_per_version_with_entries():
    changelog = get_changelog_from_path(os.path.join(ROOT, 'CHANGELOG.rst'), PACKAGE)
    read = {version: (date.strftime('%Y-%m-%d'), content)
            for version, date, content in changelog.foreach_version()}
    assert {v: d for v, (d, _) in read.items()} == dict(sections())
    for version, (_, content) in read.items():
        assert str(content[0]).strip().startswith('*'), f'{version} has no entries'


def test_versions_are_the_rounds_in_order_with_dates_that_never_go_back():
    found = sections()[::-1]
    versions = [tuple(map(int, v.split('.'))) for v, _ in found]
    # One minor version per round, from 0.1.0 on.
    assert versions == [(0, minor, 0) for minor in range(1, len(versions) + 1)]
    dates = [d for _, d in found]
    assert dates == sorted(dates)


def test_package_xml_exports_the_rosdoc2_configuration():
    package = parse_package(os.path.join(ROOT, 'package.xml'))
    exports = {e.tagname: e.content for e in package.exports}
    assert exports['build_type'] == 'ament_python'
    assert os.path.isfile(os.path.join(ROOT, exports['rosdoc2']))
