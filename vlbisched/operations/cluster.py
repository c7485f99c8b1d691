"""Dask for sweeps: the cluster, and the data a task carries.

Tasks carry data, not paths: a scenario goes as its validated JSON data with the text of
any OEM file it names (:func:`scenario_data`, :func:`rebuild_scenario`), and a worker sends
back the files of the folder it wrote (:func:`folder_files`), which the client alone writes
(:func:`store_files`). A worker then needs the installed package, none of the client's files.

The default cluster is a local one (one single-threaded worker process per core); a
scheduler address uses an existing cluster.
"""

from __future__ import annotations

import json
import logging
import os
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

from vlbisched.errors import VlbischedError
from vlbisched.io import write_atomic
from vlbisched.operations.fingerprint import package_version
from vlbisched.scenario import Scenario, ScenarioError

__all__ = [
    "CONNECT_TIMEOUT_S",
    "ClusterError",
    "check_workers",
    "connect",
    "dashboard",
    "first_line",
    "folder_files",
    "rebuild_scenario",
    "scenario_data",
    "store_files",
]

#: seconds to wait for a scheduler to answer, and for its first worker
CONNECT_TIMEOUT_S = 10.0


class ClusterError(VlbischedError):
    """A Dask cluster that cannot be used: unreachable, no workers, other package versions,
    or a worker that sent back a file outside its folder."""


def scenario_data(scenario: Scenario) -> tuple[dict[str, Any], dict[int, str]]:
    """A scenario as data: its validated fields, and per spacecraft index the text of the
    OEM file its orbit names."""
    texts = {}
    for k, craft in enumerate(scenario.spacecraft):
        if craft.orbit.kind == "oem":
            try:
                texts[k] = Path(craft.orbit.path).read_text(encoding="utf-8")
            except (OSError, UnicodeDecodeError) as exc:
                raise ScenarioError(
                    f"spacecraft.{craft.name}.orbit.path: cannot read {craft.orbit.path} ({exc})"
                ) from None
    return scenario.model_dump(mode="json"), texts


def rebuild_scenario(data: dict[str, Any], oem_texts: dict[int, str], folder: Path) -> Scenario:
    """The scenario of :func:`scenario_data`, its OEM files written to ``folder`` (which
    must outlive the scenario's use)."""
    data = json.loads(json.dumps(data))
    for k, text in oem_texts.items():
        oem = folder / f"orbit-{k}.oem"
        oem.write_text(text, encoding="utf-8")
        data["spacecraft"][k]["orbit"]["path"] = str(oem)
    return Scenario.model_validate(data)


def folder_files(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (hidden ones aside), by its path relative to it."""
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and not p.name.startswith(".")
    }


def store_files(folder: Path, files: dict[str, bytes], what: str) -> None:
    """Write what a worker sent into ``folder``, each file atomically; a path that would
    leave the folder is refused (``what`` names the sender in the error)."""
    for name, blob in files.items():
        target = folder / name
        if folder.resolve() not in target.resolve().parents:
            raise ClusterError(f"{what}: the worker sent a file outside its folder: {name}")
        write_atomic(target, _bytes_writer(blob))


def _bytes_writer(blob: bytes) -> Any:
    def write(path: Path) -> None:
        path.write_bytes(blob)

    return write


def first_line(exc: BaseException | None) -> str:
    text = str(exc).strip() or repr(exc)
    return text.splitlines()[0]


def connect(
    scheduler: str | None, workers: int | None, n_tasks: int, timeout_s: float
) -> tuple[Any, Any]:
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=timeout_s, set_as_default=False), None
        except (OSError, TimeoutError) as exc:
            raise ClusterError(
                f"--scheduler {scheduler}: no Dask scheduler answered within {timeout_s:g} s "
                f"({first_line(exc)}); start one (dask scheduler) or check the address"
            ) from None
        except ValueError as exc:  # an address distributed cannot parse
            raise ClusterError(
                f"--scheduler {scheduler}: not a scheduler address ({first_line(exc)}); "
                "give one such as tcp://127.0.0.1:8786"
            ) from None
    n = workers or min(n_tasks, os.cpu_count() or 1)
    # Any free port for the dashboard: a second cluster on the machine must not collide.
    # The client reports what a point raised; the workers' own logs would only repeat it,
    # and closing the cluster makes them log lost heartbeats.
    cluster = LocalCluster(
        n_workers=max(1, n),
        threads_per_worker=1,
        processes=True,
        dashboard_address=":0",
        silence_logs=logging.CRITICAL,
    )
    return Client(cluster, set_as_default=False), cluster


def dashboard(client: Any) -> str | None:
    try:
        services = client.scheduler_info().get("services", {})
        return str(client.dashboard_link) if "dashboard" in services else None
    except (KeyError, AttributeError, OSError):
        return None


def check_workers(client: Any, timeout_s: float, where: str) -> None:
    """Every worker has this vlbisched, checked before any point is sent."""
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except (TimeoutError, OSError):
        raise ClusterError(
            f"{where}: no worker joined within {timeout_s:g} s; start workers "
            "(dask worker ADDRESS) with vlbisched installed"
        ) from None
    # version() is the standard library's, so the probe runs even where vlbisched is missing.
    found = client.run(version, "vlbisched", on_error="return")
    mine = package_version()
    names = worker_names(client)
    bad = []
    for address, answer in sorted(found.items()):
        name = names.get(address)
        worker = f"worker {name} at {address}" if name not in (None, address) else address
        if isinstance(answer, PackageNotFoundError):
            bad.append(f"{worker} has no vlbisched installed")
        elif isinstance(answer, BaseException):
            bad.append(f"{worker} did not answer ({first_line(answer)})")
        elif answer != mine:
            bad.append(f"{worker} has vlbisched {answer}")
    if bad:
        raise ClusterError(
            f"{where}: {'; '.join(bad)}; the client has {mine}: install vlbisched {mine} "
            "on every worker (the client's release or checkout)"
        )


def worker_names(client: Any) -> dict[str, str]:
    try:
        workers = client.scheduler_info().get("workers", {})
    except (AttributeError, OSError):
        return {}
    return {address: str(w.get("name", address)) for address, w in workers.items()}
