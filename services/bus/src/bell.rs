//! A bare iceoryx2 event with no payload beside it: the floor that a channel's hop is measured
//! against (`gmipc bench transport`'s "event only" rows). Not for stage traffic.

use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::node::{Bus, terminated};
use crate::wake::{listener, notifier};

fn name(bus: &Bus, topic: &str) -> Result<ServiceName, BusError> {
    // The event half of the topic's name pair, so it cannot clash with a channel's service.
    bus.names(topic).map(|(_, wake)| wake)
}

pub struct Bell {
    topic: String,
    port: Notifier<ipc::Service>,
}

impl Bell {
    pub fn new(bus: &Bus, topic: &str) -> Result<Self, BusError> {
        Ok(Self { topic: topic.to_owned(), port: notifier(bus, &name(bus, topic)?)? })
    }

    pub fn ring(&self) -> Result<(), BusError> {
        self.port.notify().map(|_| ()).map_err(|e| BusError::transfer(&self.topic, e))
    }
}

pub struct BellListener {
    topic: String,
    port: Listener<ipc::Service>,
}

impl BellListener {
    pub fn new(bus: &Bus, topic: &str) -> Result<Self, BusError> {
        Ok(Self { topic: topic.to_owned(), port: listener(bus, &name(bus, topic)?)? })
    }

    /// Sleeps until the bell rings (consuming every ring pending) or `timeout` passes.
    pub fn wait(&self, timeout: Duration) -> Result<(), BusError> {
        let rung = self.port.timed_wait(|_| {}, timeout).map_err(|e| {
            if terminated() { BusError::Terminated } else { BusError::transfer(&self.topic, e) }
        })?;
        if rung > 0 { Ok(()) } else { Err(BusError::Timeout { topic: self.topic.clone(), waited: timeout }) }
    }
}
