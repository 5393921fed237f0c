//! The event half of a channel: the sender notifies after every send, the receiver sleeps on it.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::node::{Bus, terminated};
use shared_types::limits::BUS_MAX_NODES as MAX_NODES;

/// How often a sleeping receiver looks at the termination flag (SIGINT may not interrupt the
/// kernel wait): an idle wake-up ten times a second, never a busy loop.
const TERMINATION_CHECK: Duration = Duration::from_millis(100);

fn event_service(
    bus: &Bus,
    name: &ServiceName,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, BusError> {
    bus.node
        .service_builder(name)
        .event()
        .max_nodes(MAX_NODES)
        .max_notifiers(MAX_NODES)
        .max_listeners(MAX_NODES)
        .open_or_create()
        .map_err(|e| BusError::setup(format!("event service {name}"), e))
}

pub(crate) fn notifier(bus: &Bus, name: &ServiceName) -> Result<Notifier<ipc::Service>, BusError> {
    event_service(bus, name)?
        .notifier_builder()
        .create()
        .map_err(|e| BusError::setup(format!("notifier on {name}"), e))
}

pub(crate) fn listener(bus: &Bus, name: &ServiceName) -> Result<Listener<ipc::Service>, BusError> {
    event_service(bus, name)?
        .listener_builder()
        .create()
        .map_err(|e| BusError::setup(format!("listener on {name}"), e))
}

/// Calls `poll` until it yields, sleeping on `listener` in between, until `timeout` passes.
pub(crate) fn wait_for<T>(
    listener: &Listener<ipc::Service>,
    topic: &str,
    timeout: Duration,
    mut poll: impl FnMut() -> Result<Option<T>, BusError>,
) -> Result<T, BusError> {
    let start = Instant::now();
    loop {
        if let Some(v) = poll()? {
            return Ok(v);
        }
        let waited = start.elapsed();
        if waited >= timeout {
            return Err(BusError::Timeout { topic: topic.to_owned(), waited });
        }
        if terminated() {
            return Err(BusError::Terminated);
        }
        let slice = (timeout - waited).min(TERMINATION_CHECK);
        if let Err(e) = listener.timed_wait(|_| {}, slice) {
            // A signal interrupts the wait: SIGTERM/SIGINT end it, anything else retries.
            if terminated() {
                return Err(BusError::Terminated);
            }
            if !matches!(e, iceoryx2::port::listener::ListenerWaitError::InterruptSignal) {
                return Err(BusError::transfer(topic, e));
            }
        }
    }
}
