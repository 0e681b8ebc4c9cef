"""The ament_python package builds with colcon and installs where `ros2 run` looks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = ('imu_simulator', 'gimbal_simulator', 'sf_corrector', 'sins_integrator', 'recorder',
         'player', 'host_link')
SKIP_DIRS = {'.venv', 'build', 'install', 'log', '.git', 'bags', '.pytest_cache', '.mypy_cache'}


def test_package_xml_is_format_3_ament_python() -> None:
    root = ET.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.findtext('name') == 'rollsf_ros'
    assert root.findtext('export/build_type') == 'ament_python'
    depends = {e.text for e in root.findall('exec_depend')}
    for dep in ('rclpy', 'sensor_msgs', 'std_msgs', 'nav_msgs', 'rosgraph_msgs',
                'diagnostic_msgs', 'rcl_interfaces', 'python3-numpy'):
        assert dep in depends, dep


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory: pytest.TempPathFactory) -> Path:
    venv_bin = str(Path(sys.executable).parent)
    colcon = shutil.which('colcon', path=venv_bin) or shutil.which('colcon')
    if colcon is None:
        pytest.fail('colcon is not installed: install the test extra (pip install -e .[test])')
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(ROOT, ws / 'src' / 'rollsf_ros',
                    ignore=lambda _d, names: [n for n in names if n in SKIP_DIRS])
    env = {**os.environ, 'PATH': f'{Path(sys.executable).parent}:{os.environ["PATH"]}'}
    proc = subprocess.run([colcon, 'build', '--event-handlers', 'console_direct-'],
                          cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return ws / 'install'


def test_colcon_build_installs_ros2_run_layout(colcon_install: Path) -> None:
    share = colcon_install / 'rollsf_ros' / 'share'
    assert (share / 'ament_index' / 'resource_index' / 'packages' / 'rollsf_ros').is_file()
    assert (share / 'rollsf_ros' / 'package.xml').is_file()
    assert (colcon_install / 'setup.bash').is_file()
    lib = colcon_install / 'rollsf_ros' / 'lib' / 'rollsf_ros'
    for exe in ('rollsf', *NODES):
        assert (lib / exe).is_file(), f'{exe} missing from {lib}'
        assert os.access(lib / exe, os.X_OK)


def _site_packages(install: Path) -> str:
    found = sorted((install / 'rollsf_ros' / 'lib').glob('python3*/site-packages'))
    assert found, f'no site-packages under {install}'
    return str(found[0])


def test_installed_rollsf_starts(colcon_install: Path) -> None:
    exe = colcon_install / 'rollsf_ros' / 'lib' / 'rollsf_ros' / 'rollsf'
    env = {**os.environ, 'PYTHONPATH': _site_packages(colcon_install)}
    proc = subprocess.run([sys.executable, str(exe), 'budget', '--json'], env=env,
                          capture_output=True, text=True, timeout=120, cwd='/')
    assert proc.returncode == 0, proc.stderr
    assert '0.093' in proc.stdout


BAD_PARAMETER = {
    'imu_simulator': ('duration_s:=-1.0', 'imu_simulator.duration_s'),
    'gimbal_simulator': ('encoder_cpr:=0', 'gimbal_simulator.encoder_cpr'),
    'sf_corrector': ('period_s:=0.0', 'sf_corrector.period_s'),
    'sins_integrator': ('output_rate_hz:=0.0', 'sins_integrator.output_rate_hz'),
    'recorder': ('compression:=lz4', 'compression'),
    'player': ('rate:=0.0', 'player.rate'),
    'host_link': ('gimbal.clock_drift_ppm:=5000.0', 'host_link.gimbal.clock_drift_ppm'),
}


def test_installed_nodes_start_and_reject_a_bad_parameter(colcon_install: Path) -> None:
    """What `ros2 run rollsf_ros <node> --ros-args -p ...` runs: the installed script."""
    lib = colcon_install / 'rollsf_ros' / 'lib' / 'rollsf_ros'
    env = {**os.environ, 'PYTHONPATH': _site_packages(colcon_install)}
    for node, (param, needle) in BAD_PARAMETER.items():
        proc = subprocess.run([sys.executable, str(lib / node), '--ros-args', '-p', param],
                              env=env, capture_output=True, text=True, timeout=120, cwd='/')
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        assert proc.returncode == 2, (node, proc.stderr[-2000:])
        assert len(lines) == 1, (node, proc.stderr[-2000:])
        assert needle in lines[0], (node, lines[0])
        assert 'Traceback' not in proc.stderr


WHEEL_SKIP = {*SKIP_DIRS, '__pycache__', 'dist'}


@pytest.fixture(scope='module')
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A wheel of the package, built from a copy of the tree (the tree stays clean)."""
    src = tmp_path_factory.mktemp('src') / 'rollsf_ros'
    shutil.copytree(ROOT, src, ignore=lambda _d, names: [
        n for n in names if n in WHEEL_SKIP or n.endswith('.egg-info')])
    dist = tmp_path_factory.mktemp('dist')
    # As `pip install .` builds: in an isolated build environment (setuptools from the index)
    proc = subprocess.run([sys.executable, '-m', 'pip', 'wheel', '--no-deps', '-q', '-w',
                           str(dist), str(src)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    (found,) = dist.glob('rollsf_ros-*.whl')
    return found


def test_the_wheel_carries_the_default_configuration(wheel: Path) -> None:
    import zipfile

    names = set(zipfile.ZipFile(wheel).namelist())
    for config in sorted((ROOT / 'config').glob('*.yaml')):
        assert f'rollsf_ros/data/{config.name}' in names, names


def test_a_wheel_installed_in_a_fresh_venv_runs(wheel: Path, tmp_path: Path) -> None:
    """`pip install .` (not editable) into a new venv, then `rollsf run --duration 2`.

    The new venv reuses this venv's site-packages for the dependencies (rclpy and the
    message wheels are large) through a .pth, and installs only the wheel, --no-deps.
    """
    import sysconfig

    venv = tmp_path / 'venv'
    subprocess.run([sys.executable, '-m', 'venv', '--without-pip', str(venv)], check=True,
                   timeout=120)
    deps = Path(sysconfig.get_paths()['purelib'])
    site = venv / 'lib' / f'python{sys.version_info[0]}.{sys.version_info[1]}' / 'site-packages'
    # Processed in name order: the dependencies' folder first, then the ROS wheels' hook.
    (site / '00_rollsf_deps.pth').write_text(f'{deps}\n')
    hook = deps / 'ros_wheels_bootstrapper.pth'
    if hook.is_file():
        shutil.copy(hook, site)
    # The ROS wheels find their shared libraries from sys.prefix, which is the new venv's.
    libs = [str(Path(sys.prefix) / 'lib'), *map(str, sorted(deps.glob('ros_*.libs')))]
    env = {**os.environ, 'LD_LIBRARY_PATH': os.pathsep.join(
        [*libs, os.environ.get('LD_LIBRARY_PATH', '')]), 'PYTHONNOUSERSITE': '1'}
    env.pop('PYTHONPATH', None)
    proc = subprocess.run([sys.executable, '-m', 'pip', '--python', str(venv / 'bin' / 'python'),
                           'install', '-q', '--no-deps', str(wheel)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    where = subprocess.run([str(venv / 'bin' / 'python'), '-c',
                            'import rollsf_ros.run_config as p; print(p.default_config_path())'],
                           env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert where.returncode == 0, where.stderr[-3000:]
    assert Path(where.stdout.strip()) == site / 'rollsf_ros' / 'data' / 'flight.yaml'
    run = subprocess.run([str(venv / 'bin' / 'rollsf'), 'run', '--duration', '2', '--no-progress',
                          '--out', 'tmp'], env=env, capture_output=True, text=True, timeout=300,
                         cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads((tmp_path / 'tmp' / 'report.json').read_text())
    # the lanes of config/flight.yaml, not the code's default [raw, paper]
    assert set(report['lanes']) == {'raw', 'paper', 'kalman_aided'}


def test_installed_nodes_start_from_the_written_parameters_file(colcon_install: Path,
                                                                 tmp_path: Path) -> None:
    """The separate-process commands of docs/ros2.md: `rollsf params --out FILE`, then each node
    with `--params-file FILE` (a lane's with `-r __ns:=/<lane>`). Each must take the file
    (a rejected or unparsable one exits 2 at once) and stop cleanly on SIGINT."""
    import signal
    import time

    import rclpy
    import yaml
    from rclpy.context import Context

    lib = colcon_install / 'rollsf_ros' / 'lib' / 'rollsf_ros'
    # On this test run's own domain (conftest.py): no other graph on the machine meets it.
    env = {**os.environ, 'PYTHONPATH': _site_packages(colcon_install)}
    params = tmp_path / 'flight_params.yaml'
    proc = subprocess.run([sys.executable, str(lib / 'rollsf'), 'params', '--out', str(params)],
                          env=env, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert '/paper/sins_integrator' in yaml.safe_load(params.read_text())
    starts = {
        'imu_simulator': [], 'gimbal_simulator': [], 'recorder': ['-p', 'output_dir:=bag'],
        'sf_corrector': ['-r', '__ns:=/paper'], 'sins_integrator': ['-r', '__ns:=/paper'],
    }
    procs = {
        node: subprocess.Popen([sys.executable, str(lib / node), '--ros-args', *extra,
                                '--params-file', str(params)], env=env, cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        for node, extra in starts.items()
    }
    try:
        want = {'/imu_simulator', '/gimbal_simulator', '/recorder', '/paper/sf_corrector',
                '/paper/sins_integrator'}
        seen: set[str] = set()
        context = Context()
        rclpy.init(context=context)
        try:
            watcher = rclpy.create_node('watch_params_file', context=context)
            deadline = time.monotonic() + 120.0  # imports and node creation on a loaded machine
            while not want <= seen and time.monotonic() < deadline:
                if any(p.poll() is not None for p in procs.values()):
                    break
                names = watcher.get_node_names_and_namespaces()
                seen = {f'{ns.rstrip("/")}/{n}' for n, ns in names}
                time.sleep(0.5)
            watcher.destroy_node()
        finally:
            rclpy.shutdown(context=context)
        time.sleep(1.0)  # a node that rejects a parameter exits right after it appears
        assert want <= seen, (want - seen, {n: p.poll() for n, p in procs.items()})
        for node, p in procs.items():
            assert p.poll() is None, (node, p.communicate()[1][-2000:])  # still running: accepted
            p.send_signal(signal.SIGINT)
        for node, p in procs.items():
            _, err = p.communicate(timeout=60)
            assert p.returncode == 0, (node, err[-2000:])
            assert 'Traceback' not in err, (node, err[-2000:])
    finally:
        for p in procs.values():  # only after a failed assertion: the nodes must not linger
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=30)
