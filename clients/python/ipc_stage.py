#!/usr/bin/env python3
"""A gmipc ipc stage in Python: a reference ellipse fit over the occupancy map.

Swap it in for the Rust ipc stage:

    gmipc run --stage ipc="python3 clients/python/ipc_stage.py" --out out/py

It speaks the same contract as every stage (launch/pipeline.toml): it gets --run-id and
--config (and --provider, which it ignores), opens the occupancy and mixture services of that
run with the run's limits, prints `ready`, then for every map: stamps the trace on receive,
fits one Gaussian (mean and covariance of the cells, each cell a square) to each cluster of
occupied cells, largest first, stamps the trace and publishes the mixture, and rings the
mixture's wake-up event. SIGTERM ends it cleanly. It is a reference fit to what was seen, not
a certified set: it does not cover the hidden part of an obstacle (see README "Python").
"""

import argparse
import ctypes
import sys

import numpy as np

import gmipc_bus as bus
import gmipc_types as g
import iceoryx2 as iox2

# Occupied cells closer than this (cells, Chebyshev) are one cluster, as the Rust slot head.
LINK = 2


def clusters(occupied):
    """Connected groups of the occupied (i, j) cells, largest first."""
    left = set(map(tuple, occupied))
    groups = []
    while left:
        seed = left.pop()
        stack, group = [seed], [seed]
        while stack:
            i, j = stack.pop()
            for di in range(-LINK, LINK + 1):
                for dj in range(-LINK, LINK + 1):
                    n = (i + di, j + dj)
                    if n in left:
                        left.remove(n)
                        stack.append(n)
                        group.append(n)
        groups.append(np.array(group))
    return sorted(groups, key=len, reverse=True)


def fit(header, cells, mixture):
    """Writes one component per cluster (at most K_MAX) into `mixture`."""
    grid = header.grid
    occ = np.argwhere(cells.reshape(grid.cells_y, grid.cells_x) > 0)[:, ::-1]  # (i, j)
    size = grid.cell_size
    square = size * size / 12.0
    mixture.count = 0
    for k, group in enumerate(clusters(occ)[: g.K_MAX]):
        xy = np.column_stack(
            (grid.origin[0] + (group[:, 0] + 0.5) * size, grid.origin[1] + (group[:, 1] + 0.5) * size)
        )
        mean = xy.mean(axis=0)
        d = xy - mean
        cov = d.T @ d / len(xy) + np.eye(2) * square
        c = mixture.components[k]
        c.mean[0], c.mean[1] = float(mean[0]), float(mean[1])
        c.cov[0], c.cov[1], c.cov[2] = float(cov[0, 0]), float(cov[0, 1]), float(cov[1, 1])
        c.weight = 1.0
        mixture.count = k + 1


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run-id", required=True)
    p.add_argument("--config", help="the run's config (not needed by this fit)")
    p.add_argument("--provider", help="ignored: this stage is its own provider")
    a = p.parse_args()
    stop = bus.Stop()
    n = bus.node(a.run_id, "ipc-python")
    # A stage starts before run.json is written: the names and limits are the fixed ones.
    occupancy, mixture = bus.service_name(a.run_id, "occupancy"), bus.service_name(a.run_id, "mixture")
    maps = bus.pubsub(n, occupancy, iox2.Slice[ctypes.c_uint8], g.OccupancyHeader)
    maps_sub = maps.subscriber_builder().create()
    maps_wake = bus.event(n, occupancy + "/wake").listener_builder().create()
    mix_pub = bus.pubsub(n, mixture, g.Mixture).publisher_builder().create()
    mix_wake = bus.event(n, mixture + "/wake").notifier_builder().create()
    print("ready", flush=True)
    served = 0
    while not stop.requested:
        sample = maps_sub.receive()
        if sample is None:
            try:
                maps_wake.timed_wait(iox2.Duration.from_millis(100))
            except iox2.ListenerWaitError:
                pass  # a signal interrupted the wait: `stop` says whether to leave
            continue
        received = bus.now_ns()
        header = sample.user_header().contents
        ptr, count = bus.slice_items(sample, ctypes.c_uint8)
        if count != header.grid.cells_x * header.grid.cells_y:
            print(f"[ipc-python] map {header.trace.seq}: {count} cells, grid says "
                  f"{header.grid.cells_x} x {header.grid.cells_y}; skipped", file=sys.stderr)
            continue
        cells = np.ctypeslib.as_array((ctypes.c_uint8 * count).from_address(ptr))
        mixture = g.Mixture()
        ctypes.memmove(ctypes.byref(mixture.trace), ctypes.byref(header.trace), ctypes.sizeof(g.Trace))
        mixture.robot = header.robot
        mixture.trace.stamps_ns[g.STAMP_IPC_RECEIVE] = received
        fit(header, cells, mixture)
        del cells, sample
        mixture.trace.stamps_ns[g.STAMP_IPC_PUBLISH] = bus.now_ns()
        mix_pub.send_copy(mixture)
        mix_wake.notify()
        served += 1
    print(f"[ipc-python] served {served} mixtures", file=sys.stderr)


if __name__ == "__main__":
    main()
