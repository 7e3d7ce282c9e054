"""A pytest plugin of scripts/mutation.sh: each mutant's tests run fastest first.

mutmut runs the tests that call a mutated function with ``-x``: the first failing test
ends the mutant's run. A mutant that the first test kills costs that test only, so the
order decides most of the run's time (nine mutants in ten are killed). mutmut hands its
test ids over as a set, in no useful order; this plugin sorts them by the duration mutmut
measured for each in its stats run (``mutmut-stats.json`` in the rootdir, the run's
``mutants/``), fastest first. Which tests run, and so which mutants are killed, does not
change: only how soon a mutant is found out. Tests without a recorded duration keep their
place after the timed ones. Before the stats run has written its file, nothing is sorted.

Loaded by mutmut's pytest arguments (``-p mutation_order``); mutation.sh copies this file
into the run's folder (mutmut's ``also_copy``), which mutmut puts on ``sys.path``.
"""

from __future__ import annotations

import json
from pathlib import Path

_durations: dict[str, float] | None = None


def _load(rootdir: Path) -> dict[str, float]:
    """Return {test node id: seconds} of mutmut's stats run, read once per process.

    :param rootdir: pytest's rootdir (the run's ``mutants/``).
    :return: the durations; {} if the stats run has not written them (yet).
    """
    global _durations
    if _durations is None:
        try:
            data = json.loads((rootdir / 'mutmut-stats.json').read_text())
            found = {str(k): float(v) for k, v in data.get('duration_by_test', {}).items()}
        except (OSError, ValueError, AttributeError):
            return {}  # no stats yet (mutmut's stats run itself): try again next time
        _durations = found
    return _durations


def pytest_collection_modifyitems(session, config, items) -> None:
    """Sort ``items`` in place by recorded duration, fastest first (stable for ties).

    :param session: the pytest session (unused).
    :param config: the pytest config (its rootpath holds mutmut-stats.json).
    :param items: the collected test items.
    """
    durations = _load(Path(config.rootpath))
    if not durations:
        return
    items.sort(key=lambda item: durations.get(item.nodeid, float('inf')))
