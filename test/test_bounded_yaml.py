"""Configs read within limits (issue 21): each hostile file refused in one line, exit 2.

The unit tests call the reader; the CLI tests run `rollsf run --config FILE` in a
subprocess bounded to 500 MB of address space and 10 s (test/hostile.py), as a user would.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest
import yaml
from hostile import rollsf

from rollsf_ros.bounded_yaml import MAX_DEPTH, MAX_TEXT_BYTES, LimitError, load_yaml, read_text
from rollsf_ros.param_spec import MAX_ITEMS, ParameterError
from rollsf_ros.run_config import load_config

if TYPE_CHECKING:
    from pathlib import Path

LAUGHS = ''.join(
    [f'l0: &l0 [{", ".join(["lol"] * 9)}]\n']
    + [f'l{i}: &l{i} [{", ".join([f"*l{i - 1}"] * 9)}]\n' for i in range(1, 10)]
    + ['imu_simulator:\n  ros__parameters:\n    profile: *l9\n']
)
"""A "billion laughs": 9^10 strings from 390 bytes, the last alias inline in a parameter."""
INLINE_LAUGHS = (
    'imu_simulator:\n  ros__parameters:\n    profile: [&a [x, x, x, x, x, x, x, x, x], '
    + ', '.join(f'&{chr(98 + i)} [{", ".join([f"*{chr(97 + i)}"] * 9)}]' for i in range(8))
    + ']\n'
)
"""The same, all inside `imu_simulator.profile` (issue 21's 375-byte file)."""


def _file(tmp_path: Path, text: str | bytes, name: str = 'hostile.yaml') -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding='utf-8')
    return path


def test_a_small_regular_file_is_read(tmp_path: Path) -> None:
    assert read_text(_file(tmp_path, 'a: 1\n')) == 'a: 1\n'
    assert load_yaml('a: [1, {b: 2.5}]\n') == {'a': [1, {'b': 2.5}]}


@pytest.mark.parametrize(
    'text', [LAUGHS, INLINE_LAUGHS, 'a: &x 1\nb: *x\n', 'a: &x {b: 1}\nc:\n  <<: *x\n'])
def test_an_alias_is_refused(text: str) -> None:
    with pytest.raises(LimitError, match=r'an alias \(\*\w+\) at line \d+: a ROS 2 parameters'):
        load_yaml(text)


def test_nesting_is_bounded() -> None:
    assert load_yaml('[' * MAX_DEPTH + ']' * MAX_DEPTH) is not None
    with pytest.raises(LimitError, match=f'nested deeper than {MAX_DEPTH} levels at line 1'):
        load_yaml('[' * 400_000)  # past Python's recursion limit without the bound


def test_a_number_longer_than_python_reads_is_refused() -> None:
    with pytest.raises(LimitError, match='a number too long to read'):
        load_yaml('a: ' + '9' * 5000)


def test_a_file_past_the_cap_is_refused_whatever_its_size_says(tmp_path: Path) -> None:
    big = tmp_path / 'big.yaml'
    with big.open('wb') as f:
        f.truncate(50 * 2**20)  # 50 MB, sparse
    with pytest.raises(LimitError, match='larger than 1024 KiB'):
        read_text(big)
    assert len(read_text(_file(tmp_path, 'x' * MAX_TEXT_BYTES))) == MAX_TEXT_BYTES


def test_special_files_are_refused(tmp_path: Path) -> None:
    fifo = tmp_path / 'fifo.yaml'
    os.mkfifo(fifo)
    with pytest.raises(LimitError, match='is a FIFO, not a regular file'):
        read_text(fifo)  # opened without blocking: no writer is waited for
    with pytest.raises(LimitError, match='is a character device, not a regular file'):
        read_text(type(tmp_path)('/dev/zero'))
    with pytest.raises(LimitError, match='is a folder, not a regular file'):
        read_text(tmp_path)


def test_text_that_is_not_utf8_is_refused(tmp_path: Path) -> None:
    with pytest.raises(LimitError, match=r'not UTF-8 text \(byte 3 is 0xff\)'):
        read_text(_file(tmp_path, b'a: \xff\n'))


def test_yaml_syntax_errors_stay_yaml_errors() -> None:
    with pytest.raises(yaml.YAMLError):
        load_yaml('a: [\n')


@pytest.mark.parametrize(
    ('sets', 'text'),
    [
        ([f'rollsf.lanes=[{", ".join(f"l{i}" for i in range(MAX_ITEMS + 1))}]'],
         f'rollsf.lanes: a list of {MAX_ITEMS + 1} items; at most {MAX_ITEMS}'),
        (['rollsf.lanes=[' + ', '.join(f'l{i}' for i in range(17)) + ']'],
         'and at most 16'),
        ([f'recorder.output_dir={"d" * 5000}'],
         'recorder.output_dir: a string of 5000 characters; at most 4096'),
        (['imu_simulator.profile=&a [*a]'], 'an alias (*a) at line 1'),
    ],
)
def test_values_are_bounded_before_anything_is_built(sets: list[str], text: str) -> None:
    with pytest.raises(ParameterError) as err:
        load_config(None, sets)
    assert text in str(err.value)
    assert len(str(err.value)) < 400  # a hostile value is quoted cut short


def test_a_huge_wrong_value_is_quoted_cut_short(tmp_path: Path) -> None:
    nested = '[' * 20 + ', '.join(['x'] * 10_000) + ']' * 20
    path = _file(tmp_path, f'imu_simulator:\n  ros__parameters:\n    profile: {nested}\n')
    with pytest.raises(ParameterError, match=r'imu_simulator\.profile: expected a string') as err:
        load_config(path)
    assert len(str(err.value)) < 400


# --- the command line, bounded in memory and time --------------------------------------


def _special(tmp_path: Path, kind: str) -> str:
    if kind == 'fifo':
        os.mkfifo(tmp_path / 'fifo.yaml')
        return str(tmp_path / 'fifo.yaml')
    if kind == '50MB':
        with (tmp_path / 'big.yaml').open('wb') as f:
            f.write(b'# ' + b'x' * (50 * 2**20) + b'\n')
        return str(tmp_path / 'big.yaml')
    if kind == 'deep':
        return str(_file(tmp_path, 'imu_simulator: ' + '[' * 500_000))
    if kind == 'laughs':
        return str(_file(tmp_path, LAUGHS))
    if kind == 'inline_laughs':
        return str(_file(tmp_path, INLINE_LAUGHS))
    return kind


@pytest.mark.parametrize(
    ('kind', 'said'),
    [
        ('/dev/zero', 'is a character device, not a regular file'),
        ('/dev/null', 'is a character device, not a regular file'),
        ('fifo', 'is a FIFO, not a regular file'),
        ('50MB', 'larger than 1024 KiB'),
        ('deep', 'nested deeper than 32 levels'),
        ('laughs', 'an alias (*l0) at line 2'),
        ('inline_laughs', 'an alias (*a) at line 3'),
        ('/nonexistent/x.yaml', 'cannot read the configuration (No such file or directory)'),
        ('/' + 'n' * 300 + '.yaml', 'cannot read the configuration (File name too long)'),
    ],
)
def test_rollsf_run_refuses_a_hostile_config_in_one_line(tmp_path: Path, kind: str,
                                                          said: str) -> None:
    out = tmp_path / 'out'
    line = rollsf('run', '--config', _special(tmp_path, kind), '--out', str(out)).refused()
    assert said in line
    assert not out.exists()
