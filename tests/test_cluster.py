"""Sweeps on a Dask cluster of separate processes whose workers share no files with the client.

A scheduler and two workers are started from the venv (``dask scheduler``, ``dask worker``),
each worker in a folder of its own with a private TMPDIR and, where the machine allows
``unshare -m``, an empty tmpfs over the project's ``scenarios/``. Points are one day planned
by the greedy planner, to keep the cost down. Select with ``pytest -m cluster``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from vlbisched.cli import main
from vlbisched.errors import VlbischedError
from vlbisched.operations import cluster as cluster_module
from vlbisched.operations import sweep as sweep_module
from vlbisched.operations.sweep import ClusterError, SweepError, check_workers, run_sweep

from .conftest import BHEX, ROOT

pytestmark = [
    pytest.mark.cluster,
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
    pytest.mark.filterwarnings("ignore::ResourceWarning"),
    pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning"),
]

DAY = datetime(2025, 1, 1, tzinfo=UTC)
SETS = ["terminal.gimbal_deg=60,90"]
DASK = Path(sys.executable).with_name("dask")
VOLATILE = ["solve_time_s"]
START_TIMEOUT_S = 120.0


@dataclass
class Cluster:
    address: str
    root: Path
    workers: dict[str, subprocess.Popen[bytes]]
    isolated: bool  # the workers cannot see the project's scenarios/


def _can_unshare() -> bool:
    try:
        probe = subprocess.run(
            ["unshare", "-m", "sh", "-c", f"mount -t tmpfs tmpfs {ROOT / 'scenarios'}"],
            capture_output=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return False
    return probe.returncode == 0


def _worker(root: Path, address: str, name: str, isolated: bool) -> subprocess.Popen[bytes]:
    home = root / name
    (home / "tmp").mkdir(parents=True)
    env = {**os.environ, "TMPDIR": str(home / "tmp")}
    cmd = [str(DASK), "worker", address, "--nthreads", "1", "--no-nanny", "--name", name]
    cmd += ["--local-directory", str(home / "tmp"), "--no-dashboard"]
    if isolated:
        # A private mount namespace: an empty tmpfs hides the project's scenarios/; exec
        # keeps the worker's pid the one we started.
        script = 'mount -t tmpfs tmpfs "$1" && shift && exec "$@"'
        cmd = ["unshare", "-m", "sh", "-c", script, "sh", str(ROOT / "scenarios"), *cmd]
    log = (root / f"{name}.log").open("wb")
    return subprocess.Popen(cmd, cwd=home, env=env, stdout=log, stderr=subprocess.STDOUT)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    if not DASK.is_file():
        pytest.skip(f"no dask command beside {sys.executable}")
    from dask.distributed import Client

    root = tmp_path_factory.mktemp("cluster")
    info = root / "scheduler.json"
    log = (root / "scheduler.log").open("wb")
    cmd = [str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard"]
    scheduler = subprocess.Popen(
        [*cmd, "--scheduler-file", str(info)], cwd=root, stdout=log, stderr=subprocess.STDOUT
    )
    procs: list[subprocess.Popen[bytes]] = [scheduler]
    try:
        address = _scheduler_address(info, scheduler, root / "scheduler.log")
        isolated = _can_unshare()
        workers = {name: _worker(root, address, name, isolated) for name in ("w1", "w2")}
        procs += workers.values()
        with Client(address, timeout=30, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT_S)
        yield Cluster(address, root, workers, isolated)
    finally:
        for p in procs:  # throwaway processes: no graceful close to wait for
            if p.poll() is None:
                p.kill()
            p.wait()
        log.close()


def _scheduler_address(info: Path, scheduler: subprocess.Popen[bytes], log: Path) -> str:
    """The address in the scheduler's file, once it is written whole (it appears empty
    first)."""
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        assert scheduler.poll() is None, log.read_text()
        try:
            return str(json.loads(info.read_text())["address"])
        except (OSError, ValueError, KeyError):
            time.sleep(0.1)
    raise AssertionError(f"no scheduler address in {START_TIMEOUT_S} s: {log.read_text()}")


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The two points on a local cluster: the reference the separate workers must match."""
    out = tmp_path_factory.mktemp("local") / "sweep"
    run_sweep(BHEX, SETS, "M87", DAY, DAY, out, planner="greedy", workers=2, progress=False)
    return out


def _stable(path: Path) -> pd.DataFrame:
    table = pd.read_csv(path)
    return table.drop(columns=[c for c in VOLATILE if c in table.columns])


def _activities(path: Path) -> list[Any]:
    return json.loads(path.read_text())["activities"]


def test_workers_that_share_no_files_give_the_local_sweep(
    cluster: Cluster, local_sweep: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dask.distributed import Client

    with Client(cluster.address, set_as_default=False) as client:
        cwds = client.run(os.getcwd)
        tmps = client.run(lambda: os.environ["TMPDIR"])
        sees = client.run(os.path.exists, str(BHEX))
    assert sorted(Path(c).name for c in cwds.values()) == ["w1", "w2"]
    for worker, cwd in cwds.items():
        assert Path(tmps[worker]) == Path(cwd) / "tmp"  # a private temporary folder
    if cluster.isolated:
        assert not any(sees.values())  # the project's scenarios/ is hidden from the workers
    monkeypatch.chdir(tmp_path)  # the client's own cwd differs from every worker's
    out = tmp_path / "sweep"
    run_sweep(BHEX, SETS, "M87", DAY, DAY, out, planner="greedy", scheduler=cluster.address)
    pd.testing.assert_frame_equal(_stable(out / "sweep.csv"), _stable(local_sweep / "sweep.csv"))
    # Each point's folder came back whole: the day's schedule is the local one.
    schedules = sorted(out.glob("points/*/days/2025-01-01/BHEX/schedule.json"))
    assert len(schedules) == 2
    for ours in schedules:
        theirs = local_sweep / ours.relative_to(out)
        assert _activities(ours) == _activities(theirs)
    # Nothing was written under the workers' folders but Dask's own scratch space.
    for name in ("w1", "w2"):
        assert not list((cluster.root / name).glob("**/rows.csv"))


def test_workers_on_another_version_are_refused_before_any_work(
    cluster: Cluster, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for module in (sweep_module, cluster_module):  # the tasks' version, and the probe's
        monkeypatch.setattr(module, "package_version", lambda: "0.0.0-other")
    with pytest.raises(
        ClusterError, match=r"worker w[12] at tcp://.* has vlbisched .*the client has 0\.0\.0"
    ):
        run_sweep(
            BHEX, SETS, "M87", DAY, DAY, tmp_path, planner="greedy", scheduler=cluster.address
        )
    assert not list(tmp_path.glob("points/*"))


def test_a_worker_without_the_package_is_named() -> None:
    class FakeClient:
        def wait_for_workers(self, n: int, timeout: float) -> None:
            pass

        def run(self, *args: Any, **kw: Any) -> dict[str, Any]:
            return {"tcp://10.0.0.2:4000": PackageNotFoundError("vlbisched"), "tcp://a:1": "x"}

    with pytest.raises(ClusterError) as err:
        check_workers(FakeClient(), 1.0, "tcp://s:8786")
    text = str(err.value)
    assert "tcp://10.0.0.2:4000 has no vlbisched installed" in text  # no names: addresses
    assert "tcp://a:1 has vlbisched x" in text and "\n" not in text


def test_an_unreachable_scheduler_is_one_line_within_the_timeout(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["sweep", str(BHEX), "--source", "M87", "--from", "2025-01-01", "--to", "2025-01-01"]
    args += ["--out", str(tmp_path), "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1"]
    t0 = time.monotonic()
    assert main(args) == 2
    assert time.monotonic() - t0 < 20  # the stated 1 s, plus loading the scenario
    err = capsys.readouterr().err
    assert err.startswith("vlbisched: error: --scheduler tcp://127.0.0.1:1: no Dask scheduler")
    assert "within 1 s" in err and err.count("\n") == 1


def test_a_point_that_raises_is_named_and_the_others_go_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from dask.distributed import Client, LocalCluster

    from vlbisched.operations import season

    real = season.plan_day

    def plan_day(scenario: Any, *args: Any, **kw: Any) -> Any:
        if scenario.spacecraft[0].terminal.gimbal_deg == 60:
            raise VlbischedError("gimbal 60 breaks here")
        return real(scenario, *args, **kw)

    monkeypatch.setattr(season, "plan_day", plan_day)
    # Threads in this process, so the patched planner is the one the points call.
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
        ) as lc,
        Client(lc, set_as_default=False) as client,
        pytest.raises(SweepError) as err,
    ):
        run_sweep(BHEX, SETS, "M87", DAY, DAY, tmp_path, planner="greedy", client=client)
    text = str(err.value)
    assert "1 of 2 points failed (gimbal_deg-60-" in text and "gimbal 60 breaks here" in text
    assert len(list(tmp_path.glob("points/gimbal_deg-90-*/rows.csv"))) == 1
    assert (
        not list(tmp_path.glob("points/gimbal_deg-60-*")) and not (tmp_path / "sweep.csv").exists()
    )


def test_a_killed_worker_loses_nothing_and_writes_nothing_twice(
    cluster: Cluster, local_sweep: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Last in the module: it leaves the cluster one worker short."""
    from dask.distributed import Client

    stored: list[str] = []
    real = sweep_module.store_point

    def store_point(out: Path, task: Any, result: Any) -> Path:
        stored.append(task.id)
        return real(out, task, result)

    monkeypatch.setattr(sweep_module, "store_point", store_point)
    out = tmp_path / "sweep"
    errors: list[BaseException] = []

    def run() -> None:
        try:
            run_sweep(
                BHEX,
                SETS,
                "M87",
                DAY,
                DAY,
                out,
                planner="greedy",
                scheduler=cluster.address,
                progress=False,
            )
        except BaseException as exc:  # reported by the main thread
            errors.append(exc)

    thread = threading.Thread(target=run)
    thread.start()
    killed = None
    with Client(cluster.address, set_as_default=False) as client:
        deadline = time.monotonic() + START_TIMEOUT_S
        while killed is None and time.monotonic() < deadline and thread.is_alive():
            busy = [w for w, keys in client.processing().items() if keys]
            names = {a: w["name"] for a, w in client.scheduler_info()["workers"].items()}
            if busy:
                killed = names[busy[0]]
                cluster.workers[killed].send_signal(signal.SIGKILL)
            time.sleep(0.05)
    thread.join(timeout=300)
    assert killed is not None and not thread.is_alive()
    assert cluster.workers[killed].wait(timeout=10) == -signal.SIGKILL
    assert not errors, errors
    assert sorted(stored) == sorted(set(stored)) and len(stored) == 2
    pd.testing.assert_frame_equal(_stable(out / "sweep.csv"), _stable(local_sweep / "sweep.csv"))
