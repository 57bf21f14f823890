"""The package's layers: no import circle, no arrow up, and what each layer may load."""

import ast
import pathlib

import quad_attitude_sim

PACKAGE = pathlib.Path(quad_attitude_sim.__file__).parent
# Lower layers first; a module may import its own layer and the layers below it.
LAYERS = ('physics', 'sim', 'control', 'envs', 'campaign', 'ros', 'cli')
RANK = {'physics': 0, 'sim': 1, 'control': 2, 'envs': 3, 'campaign': 3, 'ros': 3, 'cli': 4}


def _module_name(path):
    parts = path.relative_to(PACKAGE.parent).with_suffix('').parts
    return '.'.join(parts[:-1] if parts[-1] == '__init__' else parts)


def _imports(path):
    """Return every package module path imports, at any depth of the file (lazy ones too)."""
    name = _module_name(path)
    package = name if path.stem == '__init__' else name.rsplit('.', 1)[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith('quad_attitude_sim')}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split('.')
                base = base[:len(base) - node.level + 1]
                module = '.'.join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ''
            if not module.startswith('quad_attitude_sim'):
                continue
            for alias in node.names:
                candidate = f'{module}.{alias.name}'
                found.add(candidate if (PACKAGE.parent / candidate.replace('.', '/')).with_suffix(
                    '.py').exists() else module)
    return found - {name}


def _graph():
    modules = {_module_name(p): p for p in PACKAGE.rglob('*.py')}
    return {name: {m for m in _imports(path) if m in modules} for name, path in modules.items()}


def _layer(module):
    parts = module.split('.')
    return parts[1] if len(parts) > 1 and parts[1] in RANK else None


def test_every_module_sits_in_a_layer():
    assert {_layer(m) for m in _graph() if m.count('.') > 1} <= set(LAYERS)


def test_no_module_imports_a_layer_above_its_own():
    up = [(m, i) for m, imports in _graph().items() for i in imports
          if _layer(m) and _layer(i) and RANK[_layer(i)] > RANK[_layer(m)]]
    assert up == []


def _cycles(graph):
    """Return the import circles of graph {module: imported modules}, each as a path."""
    state, cycles = {}, []

    def visit(module, trail):
        state[module] = 'open'
        for other in sorted(graph[module]):
            if state.get(other) == 'open':
                cycles.append(trail[trail.index(other):] + [other])
            elif other not in state:
                visit(other, trail + [other])
        state[module] = 'done'

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])
    return cycles


def test_the_package_has_no_import_circle():
    assert _cycles(_graph()) == []


def test_the_circle_check_finds_a_circle():
    assert _cycles({'a': {'b'}, 'b': {'c'}, 'c': {'a'}, 'd': {'a'}}) == [['a', 'b', 'c', 'a']]
    assert _cycles({'a': {'b'}, 'b': set()}) == []


def test_numba_is_imported_by_the_kernel_modules_only():
    kernels = {'quad_attitude_sim.physics.compiled', 'quad_attitude_sim.physics.kernel_cache',
               'quad_attitude_sim.sim.batch',
               'quad_attitude_sim.envs.task', 'quad_attitude_sim.control.batch',
               'quad_attitude_sim.control.fused', 'quad_attitude_sim.control.rotor_loop',
               'quad_attitude_sim.control.estimation_kernel'}
    users = set()
    for path in PACKAGE.rglob('*.py'):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split('.')[0] in ('numba', 'llvmlite') for n in names):
                users.add(_module_name(path))
    assert users == kernels
