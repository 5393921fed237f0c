#!/usr/bin/env python3
"""Prints each mixture of a running gmipc run as it arrives (and, with --clouds, each point
cloud's size), from the run's run.json alone:

    gmipc run --realtime --out out/live &
    python3 clients/python/viewer.py --out out/live

It only subscribes: it cannot change the run. It ends after --count mixtures, or when no
mixture came for --idle seconds (the run is over).
"""

import argparse
import ctypes
import time

import gmipc_bus as bus
import gmipc_types as g
import iceoryx2 as iox2


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="the run's --out directory (holds run.json)")
    p.add_argument("--count", type=int, default=0, help="stop after this many mixtures (0: no limit)")
    p.add_argument("--idle", type=float, default=3.0, help="stop after this many seconds without one")
    p.add_argument("--clouds", action="store_true", help="also print each point cloud's size")
    a = p.parse_args()
    info = bus.read_run(a.out)
    run_id = info["run_id"]
    topics = {s["topic"]: s for s in info["services"]}
    assert topics["mixture"]["payload"]["type_name"] == g.Mixture.type_name()
    assert topics["mixture"]["payload"]["size"] == ctypes.sizeof(g.Mixture)
    stop = bus.Stop()
    n = bus.node(run_id, f"viewer-{int(time.time() * 1000) % 100000}")
    lim = info["limits"]
    mix = topics["mixture"]
    mixtures = bus.pubsub(n, mix["service"], g.Mixture, limits=lim).subscriber_builder().create()
    wake = bus.event(n, mix["event"], limits=lim).listener_builder().create()
    clouds = None
    if a.clouds:
        c = topics["point_cloud"]
        assert (c["payload"]["type_name"], c["user_header"]["type_name"]) == (g.Point.type_name(), g.CloudHeader.type_name())
        clouds = bus.pubsub(n, c["service"], iox2.Slice[g.Point], g.CloudHeader, limits=lim).subscriber_builder().create()
    print(f"run {run_id} ({info['mode']}, {info['scenario']} seed {info['seed']}): mixtures as they arrive", flush=True)
    seen, last = 0, time.monotonic()
    while not stop.requested and (a.count == 0 or seen < a.count):
        while clouds is not None and (c := clouds.receive()) is not None:
            h = c.user_header().contents
            _, slots = bus.slice_items(c, g.Point)
            print(f"cloud {h.trace.seq}: {slots - h.unused} points ({slots} slots)", flush=True)
        sample = mixtures.receive()
        if sample is None:
            if time.monotonic() - last > a.idle:
                break
            try:
                wake.timed_wait(iox2.Duration.from_millis(100))
            except iox2.ListenerWaitError:
                pass
            continue
        m = sample.payload().contents
        parts = []
        for c in m.components[: m.count]:
            sx, sy = c.cov[0] ** 0.5, c.cov[2] ** 0.5
            parts.append(f"({c.mean[0]:+.2f}, {c.mean[1]:+.2f}) sd {sx:.2f} x {sy:.2f} w {c.weight:.2f}")
        lag_ms = (bus.now_ns() - m.trace.stamps_ns[g.STAMP_IPC_PUBLISH]) / 1e6
        pos = m.robot.position
        print(f"mixture {m.trace.seq}: robot ({pos[0]:+.2f}, {pos[1]:+.2f}), {m.count} components "
              f"[{'; '.join(parts)}], {lag_ms:.2f} ms after publish", flush=True)
        seen, last = seen + 1, time.monotonic()
        del sample
    print(f"{seen} mixtures", flush=True)


if __name__ == "__main__":
    main()
