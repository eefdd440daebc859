"""The allowed imports between the layers (``.importlinter``, DESIGN.md "Layers") hold, and the
check would see a violation: a copy of the package with one planted import fails it. No module
imports the package from inside a function unless a heavy optional dependency is the reason,
said in a ``# lazy:`` comment at the import.
"""
import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'zeppelin_swarm'
CONFIG = ROOT / '.importlinter'

pytest.importorskip('importlinter')


def _lint(root):
    """``lint-imports`` on the package found under ``root``: (exit code, output)."""
    code = ('import sys; sys.path.insert(0, sys.argv[1]); '
            'from importlinter.cli import lint_imports; '
            'sys.exit(lint_imports(config_filename=sys.argv[2], no_cache=True))')
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE='1')
    out = subprocess.run([sys.executable, '-c', code, str(root), str(CONFIG)], cwd=root,
                         env=env, capture_output=True, text=True, timeout=300)
    return out.returncode, out.stdout + out.stderr


def _copy(tmp_path):
    dest = tmp_path / 'zeppelin_swarm'
    shutil.copytree(PACKAGE, dest, ignore=shutil.ignore_patterns('__pycache__'))
    return dest


def test_the_layer_contracts_hold():
    code, out = _lint(ROOT)
    assert code == 0 and 'BROKEN' not in out, out
    contracts = CONFIG.read_text().count('[importlinter:contract:')
    assert f'Contracts: {contracts} kept, 0 broken.' in out, out


@pytest.mark.parametrize('module, planted, contract', [
    ('core/models.py', 'from ..nodes import common', 'Layers'),            # upwards
    ('sim/mission.py', 'from ..nodes import common', 'Layers'),            # siblings
    ('ros/convert.py', 'from ..planning import cycle', 'ros is middleware only'),
    ('agent/tracking.py', 'import cyclonedds', 'core, planning, scenario, agent and sim'),
    ('planning/protocol.py', 'from . import cycle', 'no import cycles'),
])
def test_a_planted_violation_breaks_its_contract(tmp_path, module, planted, contract):
    pkg = _copy(tmp_path)
    path = pkg / module
    text = path.read_text()
    # after the module docstring, at module level (the checker reads imports, never runs them)
    doc_end = text.index('"""', text.index('"""') + 3) + 3
    path.write_text(text[:doc_end] + '\n' + planted + '  # planted\n' + text[doc_end:])
    code, out = _lint(tmp_path)
    assert code != 0, out
    broken = out.split('Broken contracts')[-1]
    assert contract in broken, out
    importer = 'zeppelin_swarm.' + module[:-3].replace('/', '.')
    # the planted import is the one reported (cycles are named relative to their package)
    assert importer in broken or f'.{Path(module).stem} ->' in broken, out


def _lazy_ok(lines, lineno):
    """A function-local import is allowed when it, or the comment lines just above its run of
    imports, says ``# lazy: <reason>``."""
    k = lineno - 1
    if '# lazy:' in lines[k]:
        return True
    k -= 1
    while k >= 0 and lines[k].strip().startswith(('from ', 'import ', '#')):
        if '# lazy:' in lines[k]:
            return True
        k -= 1
    return False


def test_no_function_local_imports_of_the_package_without_a_reason():
    found = []
    for path in sorted(PACKAGE.rglob('*.py')):
        lines = path.read_text().splitlines()
        for fn in ast.walk(ast.parse('\n'.join(lines))):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            for node in ast.walk(fn):
                own = (isinstance(node, ast.ImportFrom)
                       and (node.level > 0 or (node.module or '').startswith('zeppelin_swarm'))) \
                    or (isinstance(node, ast.Import)
                        and any(a.name.startswith('zeppelin_swarm') for a in node.names))
                if own and not _lazy_ok(lines, node.lineno):
                    found.append(f'{path.relative_to(ROOT)}:{node.lineno}: '
                                 f'{lines[node.lineno - 1].strip()}')
    assert not found, 'function-local imports of the package (hoist them, or say why with ' \
                      '"# lazy: <heavy optional dependency>"):\n' + '\n'.join(found)
