"""The allowed imports between the layers (``.importlinter``, DESIGN.md "Layers") hold, and the
check would see a violation: a copy of the package with one planted import fails it. No module
imports the package from inside a function unless a heavy optional dependency is the reason,
said in a ``# lazy:`` comment at the import (a planted one is found). The module list of
docs/INTERFACES.md ("Modules") and the README's layout name exactly the modules and folders
there are, and a module over ``LONG`` lines says at its top why it is that long.
"""
import ast
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'zeppelin_swarm'
CONFIG = ROOT / '.importlinter'
LONG = 500           # lines; a longer module says why in a 'Length (~N lines): ...' paragraph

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


def _function_local_imports(package):
    """``path:line: import`` of every function-local import of the package under ``package``
    without a ``# lazy:`` reason."""
    found = []
    for path in sorted(package.rglob('*.py')):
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
                    found.append(f'{path.relative_to(package.parent)}:{node.lineno}: '
                                 f'{lines[node.lineno - 1].strip()}')
    return found


def test_no_function_local_imports_of_the_package_without_a_reason():
    found = _function_local_imports(PACKAGE)
    assert not found, 'function-local imports of the package (hoist them, or say why with ' \
                      '"# lazy: <heavy optional dependency>"):\n' + '\n'.join(found)


@pytest.mark.parametrize('planted, found', [
    ('    from ..core import models\n', True),                      # no reason given
    ('    from zeppelin_swarm.core import models\n', True),
    ('    from ..core import models  # lazy: a test of the check\n', False),
])
def test_a_planted_function_local_import_is_found(tmp_path, planted, found):
    path = tmp_path / 'zeppelin_swarm' / 'agent' / 'targets.py'      # one module of a copy
    path.parent.mkdir(parents=True)
    text = (PACKAGE / 'agent' / 'targets.py').read_text()
    path.write_text(text + '\n\ndef _planted():\n' + planted + '    return models\n')
    hits = _function_local_imports(tmp_path / 'zeppelin_swarm')
    assert bool(hits) == found, hits


def _modules():
    """``{folder: {module names}}`` of the package (folder relative to it, '' = the top)."""
    out = {}
    for path in PACKAGE.rglob('*.py'):
        if path.name == '__init__.py':
            continue
        folder = path.parent.relative_to(PACKAGE).as_posix()
        out.setdefault('' if folder == '.' else folder, set()).add(path.stem)
    return out


def _section(text, title):
    """The lines of the markdown section ``## title`` (up to the next ``## ``)."""
    body = text.split(f'\n## {title}\n', 1)[1]
    return body.split('\n## ', 1)[0]


def _unparenthesised(text):
    """``text`` without anything inside (possibly nested) parentheses."""
    out, depth = [], 0
    for ch in text:
        depth += ch == '('
        if depth == 0:
            out.append(ch)
        depth -= ch == ')' and depth > 0
    return ''.join(out)


def test_interfaces_lists_every_module_and_no_other():
    section = _section((ROOT / 'docs/INTERFACES.md').read_text(), 'Modules')
    listed = {}
    for item in re.split(r'\n- ', '\n' + section)[1:]:
        head, _, names = item.partition(':')
        m = re.fullmatch(r'`(?:zeppelin_swarm/)?([a-z_/]*?)/?`', head.strip())
        assert m, f'docs/INTERFACES.md "Modules": expected "- `folder/`: `module` (...), ...", ' \
                  f'got {item[:60]!r}'
        listed[m.group(1)] = set(re.findall(r'`([a-z_0-9]+)`', _unparenthesised(names)))
    assert listed == _modules(), {
        'listed, no such module': {k: sorted(v - _modules().get(k, set()))
                                   for k, v in listed.items() if v - _modules().get(k, set())},
        'module not listed': {k: sorted(v - listed.get(k, set()))
                              for k, v in _modules().items() if v - listed.get(k, set())}}


def test_readme_layout_names_every_folder_and_only_real_modules():
    section = _section((ROOT / 'README.md').read_text(), 'Layout')
    folders = set(re.findall(r'`zeppelin_swarm/([a-z_]+)/`', section))
    there = {p.name for p in PACKAGE.iterdir() if (p / '__init__.py').is_file()}
    assert folders == there, (sorted(folders - there), sorted(there - folders))
    files = {p.name for p in PACKAGE.rglob('*.py')}
    named = set(re.findall(r'([a-z_0-9/]+\.py)`', section))      # `cycle.py`, `test/x.py`
    missing = [n for n in named
               if not (n in files or (ROOT / n).is_file() or (PACKAGE / n).is_file())]
    assert not missing, missing


def test_a_long_module_says_why_at_its_top():
    unexplained = []
    for path in sorted(PACKAGE.rglob('*.py')):
        text = path.read_text()
        lines = text.count('\n')
        if lines <= LONG:
            continue
        doc = ast.get_docstring(ast.parse(text)) or ''
        if not re.search(r'Length \(~\d+ lines\): \S', doc):
            unexplained.append(f'{path.relative_to(ROOT)}: {lines} lines')
    assert not unexplained, f'modules over {LONG} lines without a "Length (~N lines): why" ' \
                            'paragraph in their docstring:\n' + '\n'.join(unexplained)
