"""Opening a gmipc run's services from Python (iceoryx2 0.10 bindings).

A run's publish-subscribe service for TOPIC is "gmipc/RUN_ID/TOPIC"; after every sample its
publisher notifies the event service "gmipc/RUN_ID/TOPIC/wake", so a subscriber sleeps on that
instead of polling. Every service is created with the limits in gmipc_types (a stage that
creates one with other limits would lock the Rust stages out of it).
"""

import ctypes
import json
import signal
import time

import iceoryx2 as iox2

import gmipc_types as g


def node(run_id, name):
    """A node of the run, named RUN_ID/NAME. Signals stay Python's: see `Stop`."""
    iox2.set_log_level_from_env_or(iox2.LogLevel.Error)
    return (
        iox2.NodeBuilder.new()
        .name(iox2.NodeName.new(f"{run_id}/{name}"))
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )


def service_name(run_id, topic):
    """The name of TOPIC's service in a run (run.json lists them as "service")."""
    return f"gmipc/{run_id}/{topic}"


def pubsub(node, name, payload, header=None, limits=None):
    """Opens (or creates) the publish-subscribe service NAME: `payload` a ctypes type, or
    iox2.Slice[T] for a slice topic; `limits` run.json's "limits" (default: gmipc_types')."""
    lim = limits or {
        "max_publishers": g.MAX_PUBLISHERS,
        "max_subscribers": g.MAX_SUBSCRIBERS,
        "subscriber_max_buffer_size": g.SUBSCRIBER_MAX_BUFFER_SIZE,
        "max_nodes": g.MAX_NODES,
        "history_size": g.HISTORY_SIZE,
    }
    b = node.service_builder(iox2.ServiceName.new(name)).publish_subscribe(payload)
    if header is not None:
        b = b.user_header(header)
    return (
        b.max_publishers(lim["max_publishers"])
        .max_subscribers(lim["max_subscribers"])
        .subscriber_max_buffer_size(lim["subscriber_max_buffer_size"])
        .max_nodes(lim["max_nodes"])
        .history_size(lim["history_size"])
        .open_or_create()
    )


def event(node, name, limits=None):
    """Opens (or creates) the wake-up event service NAME (run.json: a service's "event")."""
    nodes = (limits or {}).get("event_max_listeners", g.MAX_NODES)
    return (
        node.service_builder(iox2.ServiceName.new(name))
        .event()
        .max_nodes(nodes)
        .max_notifiers(nodes)
        .max_listeners(nodes)
        .open_or_create()
    )


def slice_items(sample, item_type):
    """(address, count) of a slice sample's items. The bindings report a slice's length in
    bytes, not items, for our element types: divide by the item size."""
    s = sample.payload()
    return s.data_ptr, s.number_of_elements // ctypes.sizeof(item_type)


def now_ns():
    """The trace's clock: CLOCK_MONOTONIC nanoseconds, as the Rust stages stamp."""
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC)


def read_run(out_dir, timeout_s=30.0):
    """run.json of a run writing into OUT_DIR: waits for it (it appears before the first step)."""
    path = f"{out_dir}/run.json"
    end = time.monotonic() + timeout_s
    while True:
        try:
            with open(path) as f:
                return json.load(f)
        except (FileNotFoundError, json.JSONDecodeError):
            if time.monotonic() > end:
                raise TimeoutError(f"no readable {path} after {timeout_s} s")
            time.sleep(0.05)


class Stop:
    """SIGTERM and SIGINT set `requested`; loops check it between waits and leave cleanly."""

    def __init__(self):
        self.requested = False
        signal.signal(signal.SIGTERM, self._set)
        signal.signal(signal.SIGINT, self._set)

    def _set(self, *_):
        self.requested = True
