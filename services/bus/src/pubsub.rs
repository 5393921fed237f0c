//! Channels of fixed-size messages (mixture, command).

use core::fmt::Debug;
use core::ops::Deref;
use std::rc::Rc;
use std::time::Duration;

use bytemuck::Zeroable;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use shared_types::Validate;

use crate::error::BusError;
use crate::node::{Bus, with_limits};
use crate::wake::{listener, notifier, wait_for};

/// What both ends of a fixed-size channel need of a message type.
pub trait Message: Debug + Copy + Zeroable + ZeroCopySend + Validate + 'static {}
impl<T: Debug + Copy + Zeroable + ZeroCopySend + Validate + 'static> Message for T {}

type PortFactory<T> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>;

fn service<T: Message>(bus: &Bus, name: &ServiceName) -> Result<PortFactory<T>, BusError> {
    with_limits(bus.node.service_builder(name).publish_subscribe::<T>())
        .open_or_create()
        .map_err(|e| BusError::setup(format!("service {name}"), e))
}

pub struct Publisher<T: Message> {
    topic: String,
    port: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    wake: Notifier<ipc::Service>,
}

impl<T: Message> Publisher<T> {
    pub fn new(bus: &Bus, topic: &str) -> Result<Self, BusError> {
        let (data, wake) = bus.names(topic)?;
        let port = service::<T>(bus, &data)?
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| BusError::setup(format!("publisher on {data}"), e))?;
        Ok(Self { topic: topic.to_owned(), port, wake: notifier(bus, &wake)? })
    }

    /// Loans a zeroed sample, lets `fill` write it in place, sends it and wakes the receivers.
    pub fn send_with(&self, fill: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let sample = self.port.loan_uninit().map_err(|e| BusError::transfer(&self.topic, e))?;
        let mut sample = sample.write_payload(T::zeroed());
        fill(sample.payload_mut());
        sample.send().map_err(|e| BusError::transfer(&self.topic, e))?;
        self.wake.notify().map_err(|e| BusError::transfer(&self.topic, e))?;
        Ok(())
    }

    pub fn send(&self, value: &T) -> Result<(), BusError> {
        self.send_with(|m| *m = *value)
    }
}

/// A message read in place from shared memory; it goes back to the sender when dropped.
pub struct Received<T: Message> {
    sample: Sample<ipc::Service, T, ()>,
}

impl<T: Message> Deref for Received<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.sample.payload()
    }
}

pub struct Subscriber<T: Message> {
    topic: String,
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    wake: Listener<ipc::Service>,
    /// Ports must not outlive their node.
    _node: Rc<Node<ipc::Service>>,
}

impl<T: Message> Subscriber<T> {
    pub fn new(bus: &Bus, topic: &str) -> Result<Self, BusError> {
        let (data, wake) = bus.names(topic)?;
        let port = service::<T>(bus, &data)?
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::setup(format!("subscriber on {data}"), e))?;
        Ok(Self { topic: topic.to_owned(), port, wake: listener(bus, &wake)?, _node: bus.node.clone() })
    }

    /// The next message, if one is waiting. A message that fails validation is dropped and
    /// reported as [`BusError::Rejected`].
    pub fn try_recv(&mut self) -> Result<Option<Received<T>>, BusError> {
        receive_checked(&self.port, &self.topic)
    }

    /// Sleeps until a message arrives or `timeout` passes.
    pub fn recv(&mut self, timeout: Duration) -> Result<Received<T>, BusError> {
        let Self { topic, port, wake, .. } = self;
        wait_for(wake, topic, timeout, || receive_checked(port, topic))
    }

    /// Sleeps until a message arrives; returns it with the outcome of its validation, for a
    /// receiver that must answer even a bad message (the planner holds the robot for it).
    pub fn recv_any(
        &mut self,
        timeout: Duration,
    ) -> Result<(Received<T>, Option<shared_types::ValidationError>), BusError> {
        let Self { topic, port, wake, .. } = self;
        let received = wait_for(wake, topic, timeout, || {
            port.receive()
                .map_err(|e| BusError::transfer(topic, e))
                .map(|s| s.map(|sample| Received { sample }))
        })?;
        let verdict = received.validate().err();
        Ok((received, verdict))
    }
}

fn receive_checked<T: Message>(
    port: &iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    topic: &str,
) -> Result<Option<Received<T>>, BusError> {
    let Some(sample) = port.receive().map_err(|e| BusError::transfer(topic, e))? else {
        return Ok(None);
    };
    if let Err(error) = sample.payload().validate() {
        return Err(BusError::Rejected { topic: topic.to_owned(), error });
    }
    Ok(Some(Received { sample }))
}
