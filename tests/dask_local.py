"""A Dask cluster for the tests, every server of it on 127.0.0.1 and on a port the
system picks: with ``dashboard_address=None`` alone, distributed still serves the
scheduler's HTTP routes on port 8787, so two tests running at once (pytest-xdist)
would fight over it."""

from __future__ import annotations

import psutil


def loopback_cluster(n_workers: int, *, processes: bool):
    from distributed import LocalCluster

    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=processes,
                        protocol="tcp://", host="127.0.0.1", dashboard_address=None,
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0",
                                          "dashboard": False},
                        worker_dashboard_address="127.0.0.1:0")  # fmt: skip


def listening_beyond_loopback() -> list[str]:
    """The addresses that this process and its descendants (a cluster's nannies and
    workers) listen on that are not loopback ones, as ``pid ip:port``."""
    me = psutil.Process()
    pids = {me.pid, *(child.pid for child in me.children(recursive=True))}
    wide = []
    for conn in psutil.net_connections(kind="inet"):
        if conn.pid in pids and conn.status == psutil.CONN_LISTEN:
            ip = conn.laddr.ip
            if not (ip.startswith("127.") or ip == "::1"):
                wide.append(f"{conn.pid} {ip}:{conn.laddr.port}")
    return wide
