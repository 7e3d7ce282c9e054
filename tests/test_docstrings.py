"""The API docstrings of uam_core and uam_runtime name every parameter and what is returned.

pydocstyle checks a docstring's form, not its fields. This test reads the source (the
AST, nothing imported) of both packages: every public function, and every public method of
a public class, has ``:param <name>:`` for each of its parameters (but ``self``, ``cls``,
``*args`` and ``**kwargs``) and ``:return:`` if its body returns a value. A constructor's
parameters may be documented in its class's docstring; a property's setter shares the
getter's docstring, so it is not read.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

from conftest import ROOT

PACKAGES = [ROOT / 'src' / 'uam_core' / 'uam_core', ROOT / 'src' / 'uam_runtime' / 'uam_runtime']


def _public_defs(tree: ast.Module):
    """Yield (qualified name, function, its class or None) of each public def."""
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            if not node.name.startswith('_'):
                yield node.name, node, None
        elif isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
            for sub in node.body:
                if not isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    continue
                if sub.name.startswith('_') and sub.name != '__init__':
                    continue
                if any(isinstance(d, ast.Attribute) and d.attr in ('setter', 'deleter')
                       for d in sub.decorator_list):
                    continue
                yield f'{node.name}.{sub.name}', sub, node


def _returns_a_value(fn) -> bool:
    """Whether the function's own body (not a nested def's) has ``return <value>``."""
    stack = list(fn.body)
    while stack:
        node = stack.pop()
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef)):
            continue
        if isinstance(node, ast.Return) and node.value is not None and not (
                isinstance(node.value, ast.Constant) and node.value.value is None):
            return True
        stack.extend(ast.iter_child_nodes(node))
    return False


def undocumented(path: Path) -> list[str]:
    """Return one line per gap in a file's public docstrings: 'file:line name: what'.

    :param path: a Python source file.
    :return: the gaps (empty: every parameter and return value documented).
    """
    tree = ast.parse(path.read_text(encoding='utf-8'))
    found = []
    for name, fn, cls in _public_defs(tree):
        doc = ast.get_docstring(fn) or ''
        if fn.name == '__init__':
            doc += '\n' + (ast.get_docstring(cls) or '')
        args = fn.args
        names = [a.arg for a in args.posonlyargs + args.args + args.kwonlyargs]
        missing = [n for n in names if n not in ('self', 'cls')
                   and not re.search(rf':param {re.escape(n)}:', doc)]
        if missing:
            found.append(f'{path}:{fn.lineno} {name}: no :param: for {", ".join(missing)}')
        if fn.name != '__init__' and _returns_a_value(fn) and ':return:' not in doc:
            found.append(f'{path}:{fn.lineno} {name}: returns a value, no :return:')
    return found


def test_every_public_def_documents_its_parameters_and_return():
    files = sorted(f for package in PACKAGES for f in package.rglob('*.py'))
    assert len(files) > 40  # both packages found
    gaps = [gap for f in files for gap in undocumented(f)]
    assert gaps == [], '\n'.join(gaps)


def test_the_check_flags_an_undocumented_function(tmp_path):
    bad = tmp_path / 'bad.py'
    bad.write_text('"""A module."""\n\n\n'
                   'def scale(x, factor, *args, **kwargs):\n'
                   '    """Return x times factor.\n\n    :param x: the value [m].\n    """\n'
                   '    return x * factor\n\n\n'
                   'def _private(y):\n    return y\n\n\n'
                   'class Block:\n'
                   '    """A block.\n\n    :param period: the period [s].\n    """\n\n'
                   '    def __init__(self, period, name):\n        self.period = period\n\n'
                   '    def step(self, u):\n        """Take u."""\n        self.u = u\n')
    gaps = undocumented(bad)
    assert gaps == [f'{bad}:4 scale: no :param: for factor',
                    f'{bad}:4 scale: returns a value, no :return:',
                    f'{bad}:22 Block.__init__: no :param: for name',
                    f'{bad}:25 Block.step: no :param: for u'], gaps
