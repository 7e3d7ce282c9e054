"""Parameter files, read safely.

Bounded in size, nesting and alias expansion, regular files only; every problem is a
:class:`ParamError`, one line naming the file.

uam_core.params builds the schema and its checks on top of this (and re-exports all of it).
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path
from typing import Any

import yaml


class ParamError(ValueError):
    """A bad parameter: the message is one line naming where (file, key) and what."""


# Bounds on a parameter file, so that a hostile or broken file is refused at once with one
# line instead of exhausting the stack, the memory or the patience of the reader: the
# repository's files are a few kB, nest 5 levels and expand to a few hundred nodes.
MAX_FILE_BYTES = 1 << 20  # 1 MiB
MAX_DEPTH = 64  # nested mappings and sequences
MAX_NODES = 20_000  # scalars, mappings and sequences, every alias expanded where it is used


class YamlBoundError(yaml.YAMLError):
    """A YAML text past one of the bounds above (message: which, and where)."""


class _Loader(yaml.SafeLoader):
    """The YAML loader of the parameter files: YAML 1.2 floats, bounded, no key twice.

    YAML 1.2 floats: PyYAML (YAML 1.1) reads 1.0e9 as a string, ROS 2's parser a double.
    A key given twice in one mapping is an error (PyYAML would keep the last silently).
    Nesting deeper than MAX_DEPTH, or more than MAX_NODES nodes once every alias is expanded
    (an alias "bomb": each level refers to the one below several times), is refused while
    composing, before anything is built.
    """

    def __init__(self, stream):
        super().__init__(stream)
        self._depth = 0
        self._sizes: dict[int, int] = {}  # id(node) -> nodes under it, aliases expanded
        self._total = 0

    def _expanded(self, node) -> int:
        return self._sizes.get(id(node), 1)

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            node = super().compose_node(parent, index)  # the anchored node, shared
            if not isinstance(node, yaml.ScalarNode) and id(node) not in self._sizes:
                raise YamlBoundError(f'line {node.start_mark.line + 1}: an alias inside the '
                                     'node it refers to (a structure that contains itself)')
            self._count(self._expanded(node), node, alias=True)
            return node
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                mark = self.peek_event().start_mark
                raise YamlBoundError(f'nested more than {MAX_DEPTH} levels deep '
                                     f'(line {mark.line + 1})')
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if isinstance(node, yaml.SequenceNode):
            size = 1 + sum(self._expanded(n) for n in node.value)
        elif isinstance(node, yaml.MappingNode):
            size = 1 + sum(self._expanded(k) + self._expanded(v) for k, v in node.value)
        else:
            size = 1
        self._sizes[id(node)] = size  # the node lives in the tree: its id stays its own
        if isinstance(node, yaml.ScalarNode):
            self._count(1, node)
        return node

    def _count(self, n: int, node, alias: bool = False) -> None:
        # Scalars count once when composed, aliases by what they expand to: the total is
        # the size of the document as it would be built.
        self._total += n
        if self._total > MAX_NODES:
            what = (f'an alias to line {node.start_mark.line + 1} takes it past {MAX_NODES} '
                    'values (aliases expanded)' if alias else
                    f'more than {MAX_NODES} values (line {node.start_mark.line + 1})')
            raise YamlBoundError(what)

    def compose_document(self):
        try:
            return super().compose_document()
        finally:
            self._sizes = {}

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue  # '<<: *anchor' merges; its keys may be overridden, as YAML says
            try:
                key = self.construct_object(key_node, deep=True)
                repeated = key in seen
                seen.add(key)
            except TypeError:  # an unhashable key: the base class says so
                continue
            if repeated:
                raise yaml.constructor.ConstructorError(
                    None, None, f'duplicate key {key!r}', key_node.start_mark)
        return super().construct_mapping(node, deep)


_Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(r'''^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$''', re.X),
    list('-+0123456789.'))


def read_text_file(path: str | Path, limit: int = MAX_FILE_BYTES) -> str:
    """Return the text of a parameter file, read only if that is safe.

    Read only if it is a regular file of at most `limit` bytes (a FIFO, a device such as
    /dev/zero or a folder would block or never end).

    :param path: the file.
    :param limit: the largest size read [bytes].
    :return: the text.
    :raises ParamError: (one line naming the file) missing, not a regular file, larger than
        ``limit``, unreadable, not UTF-8.
    """
    where = str(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise ParamError(f'{where}: file not found') from None
    except OSError as exc:
        raise ParamError(f'{where}: cannot read ({exc.strerror})') from None
    if not stat.S_ISREG(info.st_mode):
        raise ParamError(f'{where}: not a regular file ({_file_kind(info.st_mode)})')
    if info.st_size > limit:
        raise ParamError(f'{where}: {info.st_size} bytes, more than the {limit} a parameter '
                         'file may have')
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the check, open() does not
        # wait for a writer; the read is bounded in any case.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
        with os.fdopen(fd, 'rb') as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ParamError(f'{where}: not a regular file')
            data = f.read(limit + 1)
    except OSError as exc:
        raise ParamError(f'{where}: cannot read ({exc.strerror})') from None
    if data is None:  # a "regular" file that would block (/proc/kmsg): not a parameter file
        raise ParamError(f'{where}: not readable without waiting (not a parameter file)')
    if len(data) > limit:
        raise ParamError(f'{where}: more than the {limit} bytes a parameter file may have')
    try:
        return data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ParamError(f'{where}: not UTF-8 text (byte {exc.start}), not a YAML file') from None


def _file_kind(mode: int) -> str:
    for test, name in ((stat.S_ISDIR, 'a folder'), (stat.S_ISFIFO, 'a FIFO'),
                       (stat.S_ISCHR, 'a character device'), (stat.S_ISBLK, 'a block device'),
                       (stat.S_ISSOCK, 'a socket')):
        if test(mode):
            return name
    return 'not a file'


def parse_yaml(text: str, where: str) -> Any:
    """Parse one YAML document within the bounds, YAML 1.2 floats, no key twice.

    The bounds: MAX_DEPTH, MAX_NODES (the text should already be at most MAX_FILE_BYTES).

    :param text: the YAML.
    :param where: the file name for messages.
    :return: the document (None if empty).
    :raises ParamError: with one line: not YAML (with its line), or past a bound.
    """
    try:
        return yaml.load(text, Loader=_Loader)
    except YamlBoundError as exc:
        raise ParamError(f'{where}: refused: {exc}') from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        line = f' line {mark.line + 1}' if mark else ''
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())
        raise ParamError(f'{where}:{line} not valid YAML ({problem})') from None
    except RecursionError:  # a bound above should come first; never a traceback
        raise ParamError(f'{where}: refused: nested too deep') from None


def config_files(config_dir: str | Path, scenario: str, controller: str,
                 trajectory: str | None = None) -> list[Path]:
    """The files of one run, in override order (the nodes get the same list).

    :param config_dir: the config folder (holding uam.yaml).
    :param scenario: the scenario's name (``scenarios/<scenario>.yaml``).
    :param controller: the law's name (``controllers/<controller>.yaml``).
    :param trajectory: a file of trajectories/ read after mission.yaml (None: mission.yaml's, the
        helix).
    :return: the files' paths, in override order.
    :raises ParamError: for a folder without uam.yaml or a missing file.
    """
    root = Path(config_dir)
    for kind, name in (('scenario', scenario), ('controller', controller),
                       ('trajectory', trajectory)):
        if name is not None and (not name or Path(name).name != name or name in ('.', '..')):
            folder = 'trajectories' if kind == 'trajectory' else f'{kind}s'
            raise ParamError(f'{kind} {name!r}: a file name of {root / folder} without '
                             f'.yaml, not a path')
    if not (root / 'uam.yaml').is_file():
        raise ParamError(f'{root}: not a config folder (no uam.yaml in it)')
    files = [root / 'uam.yaml', root / 'mission.yaml',
             root / 'controllers' / f'{controller}.yaml',
             root / 'scenarios' / f'{scenario}.yaml']
    if trajectory is not None:
        files.insert(2, root / 'trajectories' / f'{trajectory}.yaml')
    for f in files[2:]:
        if not f.exists():
            kind = f.parent.name[:-1] if f.parent.name != 'trajectories' else 'trajectory'
            choices = sorted(p.stem for p in f.parent.glob('*.yaml'))
            raise ParamError(f'{f}: no such {kind} "{f.stem}" (choices: {", ".join(choices)})')
    return files
