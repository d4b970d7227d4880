"""Process environment for ROS 2: isolated DDS domains and clean child environments.

No rclpy import here, so tests and the bring-up can prepare environments before
any node exists.

An isolated run uses ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (``OFF`` breaks
cross-process discovery, TOOLCHAIN.md) and a ROS_DOMAIN_ID claimed with an
exclusive file lock, so parallel runs on one machine never see each other.

**Local by default.** Every process the project starts and the CLI's own
participants use ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the user set
the variable (:func:`local_discovery_default`): no discovery multicast leaves the
machine. To open the graph to other machines on purpose, set it yourself, e.g.
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (or ``SYSTEM_DEFAULT``), optionally with
``ROS_STATIC_PEERS=<host>;<host>``.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import IO

__all__ = [
    "DISCOVERY_RANGE",
    "DomainClaim",
    "claim_domain_id",
    "leaked_shm_segments",
    "local_discovery_default",
    "ros_child_env",
    "shm_segments",
    "shm_segments_of_process_groups",
]

# Fast DDS maps the domain id to UDP ports; 0..101 is the portable range. 0 is
# the default domain that an unconfigured ROS tool would join, so never use it.
_FIRST_DOMAIN = 1
_LAST_DOMAIN = 101
_LOCK_DIR = Path(tempfile.gettempdir()) / "regen_suspension_domains"


class DomainClaim:
    """An exclusively held ROS_DOMAIN_ID; released by :meth:`release` or on process exit."""

    def __init__(self, domain_id: int, handle: IO[str]) -> None:
        self.domain_id = domain_id
        self._handle: IO[str] | None = handle

    def release(self) -> None:
        """Give the domain id back."""
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def __enter__(self) -> DomainClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim_domain_id(preferred: int | None = None) -> DomainClaim:
    """Claim a ROS_DOMAIN_ID no other process on this machine holds.

    Parameters
    ----------
    preferred
        Try this id first (e.g. derived from the pid); fall back to any free one.

    Raises
    ------
    RuntimeError
        If all ids in 1..101 are taken.
    """
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(range(_FIRST_DOMAIN, _LAST_DOMAIN + 1))
    if preferred is not None and _FIRST_DOMAIN <= preferred <= _LAST_DOMAIN:
        ids.remove(preferred)
        ids.insert(0, preferred)
    for domain_id in ids:
        handle = open(_LOCK_DIR / f"{domain_id}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.write(str(os.getpid()))
        handle.flush()
        return DomainClaim(domain_id, handle)
    raise RuntimeError(f"no free ROS_DOMAIN_ID in {_FIRST_DOMAIN}..{_LAST_DOMAIN}")


DISCOVERY_RANGE = "ROS_AUTOMATIC_DISCOVERY_RANGE"


def local_discovery_default(environ: dict[str, str] | os._Environ[str] | None = None) -> str:
    """Set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` in ``environ`` (default: this process) unless set.

    Call before the first ``rclpy.init`` of the process. Returns the value in effect.
    """
    env = os.environ if environ is None else environ
    if not env.get(DISCOVERY_RANGE):
        env[DISCOVERY_RANGE] = "LOCALHOST"
    return env[DISCOVERY_RANGE]


def ros_child_env(domain_id: int | None, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for a child process that runs nodes with this venv's Python.

    Sets the domain and localhost-only discovery (unless the user set
    ``ROS_AUTOMATIC_DISCOVERY_RANGE``). The ROS wheel bootstrap variables are
    kept: the child uses the same interpreter and libraries.
    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(domain_id)
    local_discovery_default(env)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    env["PYTHONUNBUFFERED"] = "1"
    return env


def shm_segments() -> set[str]:
    """Names of the Fast DDS shared-memory files currently in /dev/shm."""
    try:
        return {p.name for p in Path("/dev/shm").iterdir() if "fastrtps" in p.name or "fastdds" in p.name}
    except OSError:
        return set()


def _mapped_shm_names(pgids: set[int] | None = None) -> set[str]:
    """Names of /dev/shm files mapped or open by live processes (optionally only these process groups)."""
    names: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        if pgids is not None:
            try:
                if os.getpgid(int(proc.name)) not in pgids:
                    continue
            except OSError:
                continue
        try:
            with open(proc / "maps") as f:
                for line in f:
                    i = line.find("/dev/shm/")
                    if i >= 0:
                        names.add(line[i + 9 :].strip().split(" ")[0])
        except OSError:
            continue
        try:
            for fd in (proc / "fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("/dev/shm/"):
                    names.add(target[9:])
        except OSError:
            continue
    return names


def shm_segments_of_process_groups(pgids: set[int]) -> set[str]:
    """Fast DDS segments that processes in these process groups have mapped or open now."""
    return {n for n in _mapped_shm_names(pgids) if "fastrtps" in n or "fastdds" in n}


def leaked_shm_segments(candidates: set[str]) -> set[str]:
    """Those of ``candidates`` that still exist although no live process uses them.

    Pass the segments a set of processes used while alive
    (:func:`shm_segments_of_process_groups`), then call this after they ended:
    Fast DDS removes a participant's segments (data file and ``*_el`` lock) when
    it is closed cleanly, so what remains unmapped was left by a process that
    died without closing. Segments of unrelated processes are never blamed.
    """
    # Port segments (fastrtps_port<N>, its _el lock and sem.fastrtps_port<N>_mutex)
    # belong to a UDP-port number, not to a participant: every process that talks
    # to that port opens them and Fast DDS reuses them across runs, so a port file
    # left behind after a clean exit is not a leak. Participant segments
    # (fastrtps_<hex>) are per process and must be gone.
    new = {n for n in candidates & shm_segments() if "_port" not in n}
    if not new:
        return set()
    in_use = _mapped_shm_names()
    return {n for n in new if n not in in_use and n.removesuffix("_el") not in in_use}
