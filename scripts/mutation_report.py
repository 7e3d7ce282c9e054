"""The figures of a mutmut run and its survivors against tests/MUTATION_SURVIVORS.md.

Run by scripts/mutation.sh in the run's work folder (mutmut's ``mutants/`` beside it):

    python mutation_report.py LIST WALL_SECONDS [--write]

LIST is tests/MUTATION_SURVIVORS.md. Each survivor's status (equivalent / harmless /
open) is looked up there by its mutmut name, and when the name is not found, or names a
different change (mutmut numbers the mutants of a function in order, so a change of the
function renumbers them), by its function and its ``before -> after`` text. ``--write``
regenerates LIST: every survivor of this run under the heading of the entry it matched
(its reason kept), new survivors under "open: not analysed yet".

Exit status 0; a missing or unreadable run folder is one line and exit 2; ``--write`` after
a run that left mutants untested (it failed, was stopped, or ran some mutants only) writes
nothing and exits 3 with one line.
"""

from __future__ import annotations

import difflib
import json
import re
import sys
from pathlib import Path

UNDETECTED = ('survived', 'no tests', 'suspicious')
ENTRY = re.compile(r'^- `(?P<name>[^`]+)` \*\*(?P<status>\w+)\*\*: `(?P<before>.*)` -> '
                   r'`(?P<after>.*)`\s*$')
OPEN_HEADING = '### open: not analysed yet'


def function_of(name: str) -> str:
    """Return the mutated function's key of a mutant name (its number cut off).

    :param name: a mutmut name, ``module.x_func__mutmut_N``.
    :return: ``module.x_func``.
    """
    return re.sub(r'__mutmut_\d+$', '', name)


def _def_block(lines: list[str], name: str) -> list[str] | None:
    """Return the lines of ``def name(`` up to the next line indented as little, or None.

    mutmut's name of the copy (``x_f__mutmut_3``, ``xǁCǁm__mutmut_orig``) reads as the
    function's own (``f``, ``m``) in the ``def`` line.
    """
    own = re.sub(r'__mutmut_\w+$', '', name).split('ǁ')[-1]
    own = own[2:] if own.startswith('x_') and 'ǁ' not in name else own
    pat = re.compile(rf'^(\s*)def {re.escape(name)}\(')
    for i, ln in enumerate(lines):
        m = pat.match(ln)
        if m:
            ind = len(m.group(1))
            j = i + 1
            while j < len(lines) and (not lines[j].strip()
                                      or len(lines[j]) - len(lines[j].lstrip()) > ind):
                j += 1
            return [ln.replace(name, own) for ln in lines[i:j]]
    return None


def change_of(name: str, sources: dict) -> tuple[str, str]:
    """Return (before, after): the original and the mutated lines of a mutant, stripped.

    :param name: a mutmut name (``pkg.module.x_func__mutmut_N``; methods ``xǁClassǁm``).
    :param sources: a cache {path: lines} of the mutated sources under ``mutants/src``.
    :return: the changed lines, several joined by `` / ``; ('?', '?') if not found.
    """
    mod, _, func = name.rpartition('.x')
    func = 'x' + func
    path = Path('mutants/src', *mod.split('.')).with_suffix('.py')
    if not path.exists():
        path = Path('mutants/src', *mod.split('.'), '__init__.py')
    if path not in sources:
        sources[path] = path.read_text().splitlines() if path.exists() else []
    lines = sources[path]
    orig = _def_block(lines, re.sub(r'__mutmut_\d+$', '__mutmut_orig', func))
    mutant = _def_block(lines, func)
    if orig is None or mutant is None:
        return '?', '?'
    before, after = [], []
    for d in difflib.ndiff(orig, mutant):
        if d.startswith('- '):
            before.append(d[2:].strip())
        elif d.startswith('+ '):
            after.append(d[2:].strip())
    return ' / '.join(before), ' / '.join(after)


def read_list(path: Path) -> tuple[str, list]:
    """Return (header, entries) of a survivors list.

    :param path: the list (Markdown); a missing file gives ('', []).
    :return: the text before the first ``## `` section, and per entry a dict of name,
        status, before, after, section (the ``## `` heading) and heading (the ``### ``).
    """
    if not path.exists():
        return '', []
    text = path.read_text()
    header, _, _ = text.partition('\n## ')
    entries, section, heading = [], '', ''
    for ln in text.splitlines():
        if ln.startswith('## '):
            section, heading = ln, ''
        elif ln.startswith('### '):
            heading = ln
        else:
            m = ENTRY.match(ln)
            if m:
                entries.append(dict(m.groupdict(), section=section, heading=heading))
    return header, entries


def match(name: str, before: str, after: str, entries: list) -> dict | None:
    """Return the list's entry of a survivor, or None.

    :param name: the survivor's mutmut name.
    :param before: its original line(s).
    :param after: its mutated line(s).
    :param entries: the list's entries (:func:`read_list`).
    :return: the entry of this very change by name, else one of the same function with the
        same ``before -> after`` text; None if neither.
    """
    changed = [e for e in entries if e['before'] == before and e['after'] == after]
    for e in changed:
        if e['name'] == name:
            return e
    func = function_of(name)
    for e in changed:
        if function_of(e['name']) == func:
            return e
    return None


def main(argv: list[str]) -> int:
    """Print the run's figures and the survivors not in the list; ``--write`` rewrites it."""
    listing, wall, write = Path(argv[0]), int(argv[1]), '--write' in argv[2:]
    try:
        s = json.loads(Path('mutants/mutmut-cicd-stats.json').read_text())
        results = Path('mutmut-results.txt').read_text().splitlines()
    except (OSError, ValueError) as exc:
        print(f'mutation_report: cannot read the run in {Path.cwd()}: {exc}', file=sys.stderr)
        return 2
    survivors = [ln.split(':')[0].strip() for ln in results
                 if ln.strip() and ln.rsplit(':', 1)[-1].strip() in UNDETECTED]
    # survivors killed since by scripts/mutation_recheck.py (tests written after the run)
    rechecked: dict = {}
    for recheck in sorted(Path('mutants').glob('rechecked*.json')):  # one, or a file a shard
        rechecked.update(json.loads(recheck.read_text()))
    late = [n for n in survivors if rechecked.get(n) in ('killed', 'timed out')]
    survivors = [n for n in survivors if n not in late]
    header, entries = read_list(listing)
    sources: dict = {}
    found = {}
    for n in survivors:
        before, after = change_of(n, sources)
        found[n] = (before, after, match(n, before, after, entries))
    status = {n: (e['status'] if e else None) for n, (_, _, e) in found.items()}
    equivalent = [n for n in survivors if status[n] == 'equivalent']
    unlisted = [n for n in survivors if status[n] is None]
    core = [n for n in survivors if n.startswith('uam_core.')]
    tested = (s['killed'] + s['timeout'] + s['segfault'] + s['survived'] + s['no_tests']
              + s['suspicious'])
    print(f"killed {s['killed']}, survived {s['survived']}, timed out {s['timeout']}, "
          f"no tests {s['no_tests']}, suspicious {s['suspicious']}, segfault {s['segfault']} "
          f"(of {s['total']} mutants; wall {wall // 60} min {wall % 60} s)")
    if rechecked:
        print(f're-checked: {len(late)} of the {len(rechecked)} not detected killed by the '
              'tests written since (scripts/mutation_recheck.py); counted as killed below')
    detected = tested - len(survivors)
    print(f'score: {detected}/{tested} = {100.0 * detected / max(tested, 1):.1f}% '
          'of the mutants tested detected')
    print(f'not detected: {len(survivors)} ({len(core)} in uam_core); listed as equivalent '
          f'in tests/MUTATION_SURVIVORS.md: {len(equivalent)}; '
          f"open: {sum(status[n] == 'open' for n in survivors)}")
    non_eq = tested - len(equivalent)
    print(f'score without the equivalent mutants: {detected}/{non_eq} = '
          f'{100.0 * detected / max(non_eq, 1):.1f}%')
    codes = [c for p in Path('mutants/src/uam_core').rglob('*.meta')
             for c in json.loads(p.read_text())['exit_code_by_key'].values()]
    n_core = sum(c is not None for c in codes)  # the mutants tested (an interrupted run)
    if n_core < len(codes):
        print(f'not tested (a run of some mutants only, or one stopped before its end): '
              f'{len(codes) - n_core} of the '
              f'{len(codes)} mutants of uam_core, {s["total"] - tested} in all')
    core_eq = [n for n in equivalent if n.startswith('uam_core.')]
    print(f'uam_core: {n_core - len(core)}/{n_core - len(core_eq)} = '
          f'{100.0 * (n_core - len(core)) / max(n_core - len(core_eq), 1):.1f}% '
          'of its non-equivalent mutants killed')
    if unlisted:
        print(f'{len(unlisted)} not detected and not in tests/MUTATION_SURVIVORS.md '
              f'(see {Path.cwd()}/mutmut-results.txt; `cd {Path.cwd()} && mutmut show NAME`):')
        for n in unlisted:
            print('   ', n)
    untested = s['total'] - tested
    if write and (untested or not tested):
        # the list holds every survivor of a whole run: the survivors of part of one would
        # drop the entries (and reasons) of the mutants not run
        print(f'mutation_report: {listing} not rewritten: {untested} of the {s["total"]} '
              'mutants not tested (the run failed or was stopped)', file=sys.stderr)
        return 3
    if write:
        listing.write_text(render(header, found))
        print(f'mutation_report: {listing} rewritten ({len(survivors)} survivors)')
    return 0


def render(header: str, found: dict) -> str:
    """Return the survivors list: per package, per heading (reason), one line per mutant."""
    groups: dict = {}
    for n, (before, after, e) in found.items():
        section = e['section'] if e else '## ' + n.split('.')[0]
        heading = e['heading'] if e else OPEN_HEADING
        status = e['status'] if e else 'open'
        line = f'- `{n}` **{status}**: `{before}` -> `{after}`'
        groups.setdefault(section, {}).setdefault(heading, []).append(line)
    out = [header.rstrip('\n'), '']
    for section in sorted(groups, key=lambda t: (t != '## uam_core', t)):
        out += [section, '']

        def order(h):
            return h == OPEN_HEADING, not h.startswith('### equivalent')
        for heading in sorted(groups[section], key=order):
            out += [heading, ''] + groups[section][heading] + ['']
    return '\n'.join(out)


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
