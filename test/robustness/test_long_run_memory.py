"""Bounded memory of long runs (issue 10, item 11): a 10 h vehicle run stays well under 1 GB.

The run's road is a :class:`~regen_suspension.physics.road.StreamProfile` (generated
a block at a time), its records are folded into running sums, so a 10 h run needs
about what a 1 min one does. Before streaming, the road alone was generated whole:
599 MB peak for 1 h, ~5 GB for 10 h. Each case runs in a child process (peak RSS
from ``getrusage``) under an address-space limit, so that a regression fails with a
MemoryError instead of taking the machine's memory from everyone else.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from regen_suspension.physics import road
from regen_suspension.physics.vehicle import load_vehicle_config
from test.robustness.conftest import assert_user_error

__all__: list[str] = []

_CHILD = r"""
import json, resource, sys
resource.setrlimit(resource.RLIMIT_AS, (1536 * 2**20, 1536 * 2**20))  # 1.5 GiB: ~3.5x what a run maps
from regen_suspension.plant.run import RunConfig, VehiclePlant, build_units, run_plant

cfg = RunConfig(duration_s=float(sys.argv[1]), speed_kmh=50.0)
plant = VehiclePlant(cfg, eager_failsafe=False)
# every block of the road the whole run reads (front and rear wheels), as the run reads them
for k in range(0, cfg.n_steps + 1, plant.road.BLOCK):
    plant.road[k]


class Stop(Exception):
    pass


def progress(t_s):
    if t_s >= 4.0:
        raise Stop


try:  # then the run loop itself (back at step 0: the first road block is generated again)
    run_plant(plant, build_units(cfg), progress)
except Stop:
    pass
print(json.dumps({"peak_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "steps": plant.k}))
"""


def _peak_mb(duration_s: float) -> float:
    r = subprocess.run(
        [sys.executable, "-c", _CHILD, str(duration_s)], capture_output=True, text=True, timeout=240, check=False
    )
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["steps"] >= 2000  # the run loop ran
    return float(out["peak_MB"])


def test_ten_hour_run_needs_no_more_memory_than_a_one_minute_run() -> None:
    short = _peak_mb(60.0)
    long = _peak_mb(36000.0)  # 500 km of road at 50 km/h, every block of it generated
    assert long < 1024.0, long  # the bound per process
    assert long - short < 50.0, (short, long)  # measured 111 vs 122 MB


def test_a_whole_profile_too_big_for_the_machine_is_refused_with_the_estimate() -> None:
    need = road.profile_memory_bytes(1e10, "harmonic")
    assert need > road.available_memory_bytes()
    with pytest.raises(ValueError, match=r"length_m: a harmonic road of 1e\+07 km needs ~.* GB of memory") as exc:
        road.generate_profile("C", 1e10, seed=1, method="harmonic")
    assert "available" in str(exc.value)
    # the streamed thesis road of the same length is fine: nothing is generated before it is read
    prof = road.VehicleRoad.iso("C", 100.0, 1e8, seed=1).profile
    assert isinstance(prof, road.StreamProfile)


def test_road_command_refuses_a_harmonic_road_bigger_than_memory(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "r.csv"
    code, _, err = cli(
        "road", "--method", "harmonic", "--duration", "86400", "--speed", "500", "--dt", "1", "--out", str(out)
    )
    assert_user_error(code, err, "--duration/--speed", "GB of memory", "available")
    assert list(tmp_path.iterdir()) == []


def test_road_command_refuses_a_csv_bigger_than_the_free_disk(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    code, _, err = cli("road", "--duration", "86400", "--dt", "1e-5", "--out", str(tmp_path / "r.csv"))
    assert_user_error(code, err, "--duration/--dt", "GB of CSV", "free")
    assert list(tmp_path.iterdir()) == []


def test_long_road_command_streams_rows_to_the_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """A road longer than one block of rows: the file has every row, in order, the PSD check holds."""
    out = tmp_path / "r.csv"
    code, _, err = cli("road", "--duration", "300", "--dt", "0.002", "--speed", "90", "--out", str(out))
    assert code == 0, err
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (150001, 4)
    assert np.all(np.diff(data[:, 0]) > 0) and data[-1, 0] == pytest.approx(300.0)
    vr = road.VehicleRoad.iso(
        "C", 90 / 3.6, 300.0, 1, wheelbase_m=load_vehicle_config().wheelbase_m, track_m=1.55, dt_s=0.002
    )
    h = vr.heights(150000)
    assert np.allclose(data[:, 2], h[:, 0], atol=1e-11) and np.allclose(data[:, 3], h[:, 1], atol=1e-11)
    assert "-> class C" in err
