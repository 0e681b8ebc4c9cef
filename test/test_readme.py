"""The README keeps its promises (the two commands), and docs/configuration.md holds the
generated configuration reference."""

from __future__ import annotations

import re
from pathlib import Path

from tools.config_reference import reference

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text(encoding='utf-8')
CONFIGURATION = (ROOT / 'docs' / 'configuration.md').read_text(encoding='utf-8')

MAIN_COMMAND = 'bash tools/bootstrap.sh && .venv/bin/rollsf run'
TEST_COMMAND = 'bash tools/bootstrap.sh && .venv/bin/python -m pytest'


def test_readme_has_the_two_commands_and_ci_runs_the_test_command() -> None:
    assert f'\n{MAIN_COMMAND}\n' in README
    assert f'\n{TEST_COMMAND}\n' in README
    assert TEST_COMMAND in (ROOT / '.ci' / 'run').read_text(encoding='utf-8')


def test_configuration_reference_is_current() -> None:
    match = re.search(r'<!-- config-reference:[^\n]*-->\n(.*?)<!-- /config-reference -->',
                      CONFIGURATION, re.S)
    assert match is not None
    assert match.group(1) == reference(), 'run: python tools/config_reference.py'


def test_every_page_the_readme_links_exists() -> None:
    for link in re.findall(r'\]\(([^)#]+)\)', README):
        if '://' not in link:
            assert (ROOT / link).is_file(), link
