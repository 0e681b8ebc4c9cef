"""Fuzz of the config loader and the bag reader (issue 21): never a traceback, bounded memory.

A fixed seed drives random and structured mutations of a real parameters file and of a
real small bag (MCAP storage and metadata.yaml). Each case must either load or be refused
with the reader's own error (ParameterError, BagError): any other exception is a failure.
The cases run in one subprocess whose address space is capped at 500 MB (RLIMIT_AS), so a
case that would grow without bound fails as a MemoryError there instead of taking the
machine.
"""

from __future__ import annotations

import os
import random
import resource
import struct
import subprocess
import sys
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEED = 21
CONFIG_CASES = 1500
BAG_CASES = 1000
MEMORY_BYTES = 500 * 2**20
SOURCE_BAG = ROOT / 'bags' / 'gimbal_friction'

VALUES = ['1', '1.0', '-1e309', '1e309', '.nan', '.inf', '~', 'true', '"x"', "''", '[]', '{}',
          '[1.0, 2.0, 3.0]', '[a, b]', '&a 1', '*a', '9' * 5000, '[' * 40 + ']' * 40,
          '!!binary aGVsbG8=', '!!python/object:os.system x', '2001-12-14', '0x1F', '0o17',
          "'" + 'x' * 5000 + "'", '[' + ', '.join(['1.0'] * 300) + ']', '\udcff', '"\\0"']


def _config_case(rng: random.Random, lines: list[str]) -> tuple[str, list[str]]:
    """A mutated parameters file and --set list."""
    out = list(lines)
    for _ in range(rng.randint(1, 4)):
        kind = rng.randrange(7)
        out = out or ['']
        i = rng.randrange(len(out))
        if kind == 0 and ':' in out[i]:  # a value replaced
            key = out[i].split(':', 1)[0]
            out[i] = f'{key}: {rng.choice(VALUES)}'
        elif kind == 1:
            del out[i]
        elif kind == 2:
            out.insert(i, out[rng.randrange(len(out))])
        elif kind == 3:
            out[i] = ' ' * rng.randint(0, 6) + out[i].lstrip()
        elif kind == 4:  # a byte flipped
            text = out[i]
            if text:
                j = rng.randrange(len(text))
                out[i] = text[:j] + chr(rng.randrange(32, 0x3000)) + text[j + 1:]
        elif kind == 5:
            out = out[:i]  # truncated
            if not out:
                out = ['']
        else:
            out.insert(i, rng.choice(['a: &x [1, 2]', 'b: *x', '<<: *x', '---', '...', '%YAML 1.1',
                                      '? [complex, key]', ': value', '- item']))
    sets = [f'{rng.choice(["imu_simulator", "rollsf", "/p/sf_corrector", "x"])}.'
            f'{rng.choice(["duration_s", "lanes", "period_s", "seed", "y"])}='
            f'{rng.choice(VALUES)}' for _ in range(rng.randint(0, 2))]
    return '\n'.join(out) + '\n', sets


def _small_bag(folder: Path) -> Path:
    """A real bag of ≈300 messages in several chunks: the first 0.05 s of a shipped flight."""
    from rollsf_ros import qos
    from rollsf_ros.bag import BagWriter, read_raw

    raw = read_raw(SOURCE_BAG)
    start = raw.messages[0][1]
    with BagWriter(folder) as bag:
        for topic, msgtype in raw.types.items():
            bag.add_topic(topic, msgtype, qos.SENSOR_STREAM)
        for topic, log_ns, data in raw.messages:
            if log_ns - start < 50_000_000:
                bag.write(topic, log_ns, data)
    return folder


def _mutate_bytes(rng: random.Random, data: bytes) -> bytes:
    """Random and structured damage of an MCAP file."""
    buf = bytearray(data)
    kind = rng.randrange(6)
    if kind == 0:  # bytes flipped
        for _ in range(rng.randint(1, 8)):
            buf[rng.randrange(len(buf))] = rng.randrange(256)
    elif kind == 1:  # truncated
        del buf[rng.randrange(len(buf)):]
    elif kind == 2:  # bytes inserted or removed
        i = rng.randrange(len(buf))
        if rng.random() < 0.5:
            buf[i:i] = rng.randbytes(rng.randint(1, 64))
        else:
            del buf[i:i + rng.randint(1, 64)]
    elif kind == 3:  # a 64-bit field made huge or odd (a record length, a size, a time)
        i = rng.randrange(max(1, len(buf) - 8))
        value = rng.choice([2**63, 2**64 - 1, 2**32, 2**62, 0, len(buf) * 2])
        buf[i:i + 8] = struct.pack('<Q', value)
    elif kind == 4:  # a 32-bit length made huge
        i = rng.randrange(max(1, len(buf) - 4))
        buf[i:i + 4] = struct.pack('<I', rng.choice([2**32 - 1, 2**31, 10**9]))
    else:  # a record header anywhere: an opcode and a length
        i = rng.randrange(max(1, len(buf) - 9))
        buf[i:i + 9] = struct.pack('<BQ', rng.randrange(0x12), rng.choice([2**63, 9, 2**40]))
    return bytes(buf)


def _worker(seed: int) -> int:
    """Run every case; print the first one that raises something else, and return 1."""
    import tempfile

    from rollsf_ros.bag import BagError, read_bag, read_raw
    from rollsf_ros.param_spec import ParameterError
    from rollsf_ros.run_config import default_config_path, load_config

    rng = random.Random(seed)
    outcomes = {'config loaded': 0, 'config refused': 0, 'bag read': 0, 'bag refused': 0}
    lines = default_config_path().read_text(encoding='utf-8').splitlines()
    tmp = Path(tempfile.mkdtemp(prefix='rollsf_fuzz_'))
    config = tmp / 'config.yaml'
    for case in range(CONFIG_CASES):
        text, sets = _config_case(rng, lines)
        config.write_text(text, encoding='utf-8', errors='surrogateescape')
        try:
            load_config(config, sets)
            outcomes['config loaded'] += 1
        except ParameterError as err:
            outcomes['config refused'] += 1
            if '\n' in str(err):
                print(f'config case {case}: not one line: {err}', file=sys.stderr)
                return 1
        except Exception:
            print(f'config case {case}: {sets}\n{text}', file=sys.stderr)
            traceback.print_exc()
            return 1
    bag = _small_bag(tmp / 'bag')
    mcap = next(bag.glob('*.mcap'))
    pristine, meta = mcap.read_bytes(), (bag / 'metadata.yaml').read_text()
    for case in range(BAG_CASES):
        if rng.random() < 0.1:
            text, _ = _config_case(rng, meta.splitlines())
            (bag / 'metadata.yaml').write_text(text, errors='surrogateescape')
            mcap.write_bytes(pristine)
        else:
            (bag / 'metadata.yaml').write_text(meta)
            mcap.write_bytes(_mutate_bytes(rng, pristine))
        partial = rng.random() < 0.5
        try:
            if rng.random() < 0.5:
                read_bag(bag, allow_partial=partial)
            else:
                read_raw(mcap if rng.random() < 0.3 else bag, allow_partial=partial)
            outcomes['bag read'] += 1
        except BagError as err:
            outcomes['bag refused'] += 1
            if '\n' in str(err):
                print(f'bag case {case}: not one line: {err}', file=sys.stderr)
                return 1
        except Exception:
            print(f'bag case {case} (allow_partial={partial})', file=sys.stderr)
            traceback.print_exc()
            return 1
    print(f'{CONFIG_CASES} config cases, {BAG_CASES} bag cases: no traceback')
    print(' '.join(f'{k.replace(" ", "_")}={n}' for k, n in outcomes.items()))
    return 0


def _bounded() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_BYTES, MEMORY_BYTES))


def test_fuzz_the_config_loader_and_the_bag_reader() -> None:
    env = {**os.environ, 'PYTHONPATH': str(ROOT), 'OPENBLAS_NUM_THREADS': '1'}
    done = subprocess.run([sys.executable, __file__, str(SEED)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600, check=False,
                          preexec_fn=_bounded)
    assert done.returncode == 0, done.stderr[-6000:]
    said, counts = done.stdout.strip().splitlines()
    assert said == f'{CONFIG_CASES} config cases, {BAG_CASES} bag cases: no traceback'
    outcomes = {k: int(v) for k, v in (x.split('=') for x in counts.split())}
    # The mutations reach both sides of each reader: not all refused, not all accepted.
    assert all(n > 0.05 * min(CONFIG_CASES, BAG_CASES) for n in outcomes.values()), outcomes


if __name__ == '__main__':
    raise SystemExit(_worker(int(sys.argv[1])))
