"""Print the configuration reference (Markdown) from the parameter specs in rollsf_ros.params.

The default column is what a user gets: the value of the embedded default configuration
(config/flight.yaml), with the node's own default beside it where the two differ (what a
node started without the file uses). A lane node's table is what its `/**/` section and
each lane's own section (`/<lane>/sf_corrector`) may set. The reference section of
docs/configuration.md is this script's output; test/test_readme.py keeps them equal.
"""

from __future__ import annotations

from typing import Any

from rollsf_ros.params import LANE_NODES, NODES, RUN
from rollsf_ros.run_config import load_config


def _show(value: Any) -> str:
    return repr(value) if isinstance(value, str) else str(value)


def reference() -> str:
    """The configuration reference as Markdown tables, one per node."""
    shipped = load_config().nodes  # the embedded default configuration
    out: list[str] = []
    for node, specs in {**NODES, 'rollsf': RUN}.items():
        key = f'`/**/{node}`, `/<lane>/{node}`' if node in LANE_NODES else f'`{node}`'
        out += [f'**{key}**', '', '| parameter | default | unit | allowed | meaning |',
                '|---|---|---|---|---|']
        for s in specs:
            allowed = s.allowed() if (s.choices or s.low is not None) else ''
            value = shipped[node][s.name]
            default = f'`{_show(value)}`'
            if value != s.default:
                default += f' (built-in: `{_show(s.default)}`)'
            out.append(f'| `{s.name}` | {default} | {s.unit} | {allowed} | {s.description} |')
        out.append('')
    return '\n'.join(out).rstrip() + '\n'


if __name__ == '__main__':
    print(reference(), end='')
