"""What setup.py installs: the package, not the benchmarks; test modules of distinct names."""

import glob
import hashlib
import os
import runpy

from ament_index_python.packages import get_package_prefix
import setuptools

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PACKAGE = 'quad_attitude_sim'


def digest(path):
    with open(path, 'rb') as f:
        return hashlib.sha256(f.read()).hexdigest()


def setup_arguments(monkeypatch):
    """Return the keyword arguments setup.py passes to setuptools.setup (run in the repo)."""
    given = {}
    monkeypatch.chdir(REPO)
    monkeypatch.setattr(setuptools, 'setup', lambda **kwargs: given.update(kwargs))
    runpy.run_path(os.path.join(REPO, 'setup.py'), run_name='__main__')
    return given


def test_setup_py_installs_the_package_and_no_benchmarks_package(monkeypatch):
    arguments = setup_arguments(monkeypatch)
    packages = arguments['packages']
    assert PACKAGE in packages and 'benchmarks' not in packages
    assert all(p == PACKAGE or p.startswith(PACKAGE + '.') for p in packages), packages
    # Every sub-package of the source tree is installed (nothing is left out by the filter).
    source = {os.path.relpath(os.path.dirname(f), REPO).replace(os.sep, '.')
              for f in glob.glob(os.path.join(REPO, PACKAGE, '**', '__init__.py'),
                                 recursive=True)}
    assert set(packages) == source
    files = [f for _, names in arguments['data_files'] for f in names]
    assert not [f for f in files if f.startswith('benchmarks')], files


def test_the_installed_package_holds_no_benchmark_module():
    prefix = get_package_prefix(PACKAGE)
    [site] = glob.glob(os.path.join(prefix, 'lib', 'python3*', 'site-packages'))
    assert os.path.isdir(os.path.join(site, PACKAGE))
    assert 'benchmarks' not in os.listdir(site)
    installed = [os.path.join(root, name) for root, _, names in os.walk(prefix)
                 for name in names]
    assert not [f for f in installed if 'benchmarks' in f.split(os.sep)]
    modules = [f for f in installed if f.endswith('.py')]
    assert not [f for f in modules if os.path.basename(f).startswith('bench')]
    # Nor a benchmark module, or one of its programs, copied under another name.
    benchmarks = glob.glob(os.path.join(REPO, 'benchmarks', '**', '*.py'), recursive=True)
    assert len(benchmarks) > 5
    ours = {digest(f): os.path.relpath(f, REPO) for f in benchmarks
            if os.path.getsize(f) > 200}
    copies = [(f, ours[digest(f)]) for f in modules if digest(f) in ours]
    assert not copies


def test_no_two_test_modules_share_a_name():
    # make test collects every layer in one pytest session, and pytest imports a test
    # module of a folder without __init__.py by its file name alone.
    modules = {}
    for path in glob.glob(os.path.join(REPO, 'test', '**', 'test_*.py'), recursive=True):
        modules.setdefault(os.path.basename(path), []).append(os.path.relpath(path, REPO))
    assert len(modules) > 40
    assert not {name: paths for name, paths in modules.items() if len(paths) > 1}


def test_peers_benchmark_reports_a_missing_peer_and_ours(tmp_path, monkeypatch):
    """benchmarks.peers names a peer that is not installed instead of guessing its figure."""
    from benchmarks import peers
    monkeypatch.setattr(peers, 'PEERS_ROOT', str(tmp_path))
    figures = {'vector env step() (motors)': [{'ns_per_body_step': 100.0, 'n': 64,
                                               'steps_per_call': 1, 'model': 'ours'}],
               'l2f': [peers._peer('l2f', 64)]}
    lines = peers.table(figures)
    assert 'not installed' in figures['l2f'][0]['missing']
    assert any(line.startswith('l2f') and 'not installed' in line for line in lines)
    assert any(line.startswith('vector env') and ' 1.00 ' in line for line in lines)


def test_against_compares_shared_figures_by_their_sense():
    """benchmarks.against: times are better lower, rates higher, beyond the tolerance."""
    from benchmarks import against
    base = [{'rk4_step_us': {'project': 2.0}, 'env_steps_per_s': {'vector_env': 100.0},
             'ratios': {'a / b': 1.0}, 'machine': {'cpus': 2}}] * 3
    current = [{'rk4_step_us': {'project': 2.2}, 'env_steps_per_s': {'vector_env': 104.0},
                'ratios': {'a / b': 9.0}, 'only_here_us': 1.0}] * 3
    base = [dict(r, simulator_us_per_step={'motors': 10.0}) for r in base]
    current = [dict(r, simulator_us_per_step={'motors': 11.0}) for r in current]
    rows = {row[0]: row[4] for row in against.compare(base, current, 0.05)}
    assert rows == {'rk4_step_us.project': 'WORSE', 'env_steps_per_s.vector_env': 'same',
                    'ratios.a / b': '', 'simulator_us_per_step.motors': 'WORSE'}
