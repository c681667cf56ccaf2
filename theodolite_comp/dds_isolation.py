"""Keep DDS traffic on this machine and apart from other runs.

Tests, the demo and the benchmarks call :func:`isolate_dds` before rclpy is
initialised. It sets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (without it
Fast DDS multicasts discovery out of the network interface) and claims a
``ROS_DOMAIN_ID`` that no other run on this machine holds, by an exclusive
lock on a file per domain id, held for the life of the process.

On a ship, the nodes must see the INS and GPS drivers on the network: there
set ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (or leave it unset) and the
ship's ``ROS_DOMAIN_ID`` yourself; this module is for isolated runs only.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from pathlib import Path
from typing import IO

# Domain ids 0..101 are usable on Linux with Fast DDS's default port mapping;
# 0 is everybody's default, so isolated runs avoid it.
FIRST_DOMAIN_ID = 1
LAST_DOMAIN_ID = 101

_held: dict[int, IO[bytes]] = {}


def _lock_dir() -> Path:
    directory = Path(tempfile.gettempdir()) / "theodolite_comp_dds_domains"
    directory.mkdir(mode=0o777, exist_ok=True)
    return directory


def claim_domain_id() -> int:
    """Claim a ROS domain id unused by other isolated runs on this machine.

    The claim lasts until the process exits (the lock dies with it).

    Raises:
        RuntimeError: All domain ids 1..101 are held by other processes.
    """
    start = FIRST_DOMAIN_ID + os.getpid() % (LAST_DOMAIN_ID - FIRST_DOMAIN_ID + 1)
    span = LAST_DOMAIN_ID - FIRST_DOMAIN_ID + 1
    for step in range(span):
        domain_id = FIRST_DOMAIN_ID + (start - FIRST_DOMAIN_ID + step) % span
        handle = (_lock_dir() / f"domain_{domain_id}.lock").open("ab")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _held[domain_id] = handle
        return domain_id
    msg = f"every ROS domain id {FIRST_DOMAIN_ID}..{LAST_DOMAIN_ID} is held by another run"
    raise RuntimeError(msg)


def isolate_dds(environ: dict[str, str] | None = None) -> int:
    """Set this process's (or the given) environment for machine-local, private DDS.

    Claims one domain id per process, on the first call; later calls reuse it.

    Returns:
        The ROS_DOMAIN_ID in force.
    """
    env = os.environ if environ is None else environ
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; conflicts with the range
    domain_id = next(iter(_held)) if _held else claim_domain_id()
    env["ROS_DOMAIN_ID"] = str(domain_id)
    return domain_id
