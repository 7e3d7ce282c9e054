"""The paper's experiment: its scenarios and controllers, its RMSE table, our outputs."""

from __future__ import annotations

import json
from pathlib import Path

SCENARIOS = ('nominal', 'uav_force_x', 'tip_mass')

CONTROLLERS = ('stwca', 'pid')


# Section IV of the paper: end-effector position [m] and rotation RMSE.
PAPER_RMSE = {
    ('nominal', 'stwca'): (0.1187, 6.8767e-4), ('nominal', 'pid'): (0.1261, 0.0246),
    ('uav_force_x', 'stwca'): (0.1226, 0.0011), ('uav_force_x', 'pid'): (0.1279, 0.0256),
    ('tip_mass', 'stwca'): (0.1187, 7.1349e-4), ('tip_mass', 'pid'): (0.1519, 3.5637),
}


def paper_table(metrics: list[dict]) -> str:
    """Our RMSE beside the paper's (section IV)."""
    rows = ['scenario      controller   pos RMSE [m]          rot RMSE [rad]',
            '                           ours      paper       ours        paper']
    for m in metrics:
        pp = PAPER_RMSE.get((m['scenario'], m['controller']), (float('nan'),) * 2)
        rows.append(f"{m['scenario']:<13} {m['controller']:<10} {m['pos_rmse']:<9.4f} "
                    f"{pp[0]:<11.4f} {m['rot_rmse']:<11.4g} {pp[1]:.4g}")
    wins = []
    for scen in dict.fromkeys(m['scenario'] for m in metrics):
        by = {m['controller']: m for m in metrics if m['scenario'] == scen}
        if 'stwca' in by and 'pid' in by:
            for key in ('pos_rmse', 'rot_rmse'):
                ok = by['stwca'][key] < by['pid'][key]
                wins.append(f"{scen} {key[:3]}: STWCA {'<' if ok else '>='} PID")
    return '\n'.join(rows + ([''] + wins if wins else []))

def write_paper_outputs(runs, metrics, out: Path, what: str) -> None:
    """The RMSE table, metrics.json and the figures of a `uam paper` run, and a summary."""
    from .plots import paper_figures
    table = paper_table(metrics)
    (out / 'rmse_table.txt').write_text(table + '\n')
    (out / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    figs = paper_figures(runs, out)
    print(table)
    print(f'\n{len(figs)} figures, {what}')
