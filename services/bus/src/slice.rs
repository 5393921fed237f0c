//! Channels of a header plus a variable-length slice (point cloud, occupancy, truth), loaned
//! from shared memory so the producer writes in place and the consumer reads in place.

use core::fmt::Debug;
use std::rc::Rc;
use std::time::Duration;

use bytemuck::Zeroable;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use shared_types::ValidationError;

use crate::error::BusError;
use crate::node::{Bus, with_limits};
use crate::wake::{listener, notifier, wait_for};

pub trait Header: Debug + Copy + Default + ZeroCopySend + 'static {}
impl<T: Debug + Copy + Default + ZeroCopySend + 'static> Header for T {}
pub trait Item: Debug + Copy + Zeroable + ZeroCopySend + 'static {}
impl<T: Debug + Copy + Zeroable + ZeroCopySend + 'static> Item for T {}

/// Checks a received header and slice; the default for each message lives in shared_types.
pub type Validator<H, T> = fn(&H, &[T]) -> Result<(), ValidationError>;

type PortFactory<H, T> =
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [T], H>;

fn service<H: Header, T: Item>(bus: &Bus, name: &ServiceName) -> Result<PortFactory<H, T>, BusError> {
    with_limits(bus.node.service_builder(name).publish_subscribe::<[T]>().user_header::<H>())
        .open_or_create()
        .map_err(|e| BusError::setup(format!("service {name}"), e))
}

pub struct SlicePublisher<H: Header, T: Item> {
    topic: String,
    port: iceoryx2::port::publisher::Publisher<ipc::Service, [T], H>,
    wake: Notifier<ipc::Service>,
    max_len: usize,
}

impl<H: Header, T: Item> SlicePublisher<H, T> {
    /// A publisher whose samples hold up to `max_len` items (memory is reserved once, here).
    pub fn new(bus: &Bus, topic: &str, max_len: usize) -> Result<Self, BusError> {
        let (data, wake) = bus.names(topic)?;
        let port = service::<H, T>(bus, &data)?
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(AllocationStrategy::Static)
            .max_loaned_samples(2)
            .create()
            .map_err(|e| BusError::setup(format!("publisher on {data}"), e))?;
        Ok(Self { topic: topic.to_owned(), port, wake: notifier(bus, &wake)?, max_len })
    }

    pub fn max_len(&self) -> usize {
        self.max_len
    }

    fn check_len(&self, len: usize) -> Result<(), BusError> {
        if len > self.max_len {
            return Err(BusError::Transfer {
                topic: self.topic.clone(),
                detail: format!("{len} items exceed the channel's limit of {}", self.max_len),
            });
        }
        Ok(())
    }

    /// Sends `len` items, each written once straight into shared memory by `item(i)`.
    pub fn send_from_fn(
        &self,
        len: usize,
        header: impl FnOnce(&mut H),
        item: impl FnMut(usize) -> T,
    ) -> Result<(), BusError> {
        self.check_len(len)?;
        let mut sample = self.port.loan_slice_uninit(len).map_err(|e| BusError::transfer(&self.topic, e))?;
        header(sample.user_header_mut());
        self.finish(sample.write_from_fn(item))
    }

    /// `send_from_fn`, with `stamp` seeing the header once the items are written, just before
    /// the send (for timestamps that must exclude the producer's own write). Returns when the
    /// sample was handed over and when the wake-up event was signalled (CLOCK_MONOTONIC ns), so
    /// a benchmark can split the hop.
    pub fn send_from_fn_stamped(
        &self,
        len: usize,
        header: impl FnOnce(&mut H),
        item: impl FnMut(usize) -> T,
        stamp: impl FnOnce(&mut H),
    ) -> Result<SendStamps, BusError> {
        self.check_len(len)?;
        let mut sample = self.port.loan_slice_uninit(len).map_err(|e| BusError::transfer(&self.topic, e))?;
        header(sample.user_header_mut());
        let mut sample = sample.write_from_fn(item);
        stamp(sample.user_header_mut());
        sample.send().map_err(|e| BusError::transfer(&self.topic, e))?;
        let sent_ns = shared_types::monotonic_ns();
        self.wake.notify().map_err(|e| BusError::transfer(&self.topic, e))?;
        Ok(SendStamps { sent_ns, notified_ns: shared_types::monotonic_ns() })
    }

    /// Sends a copy of `items`.
    pub fn send_from_slice(&self, header: impl FnOnce(&mut H), items: &[T]) -> Result<(), BusError> {
        self.check_len(items.len())?;
        let mut sample =
            self.port.loan_slice_uninit(items.len()).map_err(|e| BusError::transfer(&self.topic, e))?;
        header(sample.user_header_mut());
        self.finish(sample.write_from_slice(items))
    }

    /// Sends a slice of `len` slots that `fill` writes in place through a [`SlotWriter`], for a
    /// producer that learns how many items it has only while writing them (the camera's ray
    /// casting). Slots it leaves are zeroed; returns how many it wrote.
    pub fn send_in_place(
        &self,
        len: usize,
        fill: impl FnOnce(&mut H, &mut SlotWriter<'_, T>),
    ) -> Result<usize, BusError> {
        self.check_len(len)?;
        let mut sample = self.port.loan_slice_uninit(len).map_err(|e| BusError::transfer(&self.topic, e))?;
        let mut header = H::default();
        let mut writer = SlotWriter { slots: sample.payload_mut(), written: 0 };
        fill(&mut header, &mut writer);
        let written = writer.written;
        for slot in &mut writer.slots[written..] {
            slot.write(T::zeroed());
        }
        *sample.user_header_mut() = header;
        // SAFETY: the writer initialised slots [0, written) and the loop above the rest.
        let sample = unsafe { sample.assume_init() };
        self.finish(sample)?;
        Ok(written)
    }

    /// Sends `len` zeroed items after `fill` wrote header and items in place (for scattered
    /// writes such as rasterizing into a grid).
    pub fn send_zeroed(&self, len: usize, fill: impl FnOnce(&mut H, &mut [T])) -> Result<(), BusError> {
        self.check_len(len)?;
        let sample = self.port.loan_slice_uninit(len).map_err(|e| BusError::transfer(&self.topic, e))?;
        let mut sample = sample.write_from_fn(|_| T::zeroed());
        let mut header = *sample.user_header();
        fill(&mut header, sample.payload_mut());
        *sample.user_header_mut() = header;
        self.finish(sample)
    }

    fn finish(&self, sample: iceoryx2::sample_mut::SampleMut<ipc::Service, [T], H>) -> Result<(), BusError> {
        sample.send().map_err(|e| BusError::transfer(&self.topic, e))?;
        self.wake.notify().map_err(|e| BusError::transfer(&self.topic, e))?;
        Ok(())
    }
}

/// When `send_from_fn_stamped` handed its sample over and signalled the wake-up event.
#[derive(Debug, Clone, Copy)]
pub struct SendStamps {
    pub sent_ns: u64,
    pub notified_ns: u64,
}

/// Appends items to a loaned slice, front to back; pushes past its end are refused.
pub struct SlotWriter<'a, T> {
    slots: &'a mut [core::mem::MaybeUninit<T>],
    written: usize,
}

impl<T> SlotWriter<'_, T> {
    /// Writes the next slot; false (and nothing written) when the slice is full.
    pub fn push(&mut self, item: T) -> bool {
        match self.slots.get_mut(self.written) {
            Some(slot) => {
                slot.write(item);
                self.written += 1;
                true
            }
            None => false,
        }
    }

    pub fn written(&self) -> usize {
        self.written
    }

    pub fn capacity(&self) -> usize {
        self.slots.len()
    }
}

/// A header and slice read in place from shared memory.
pub struct ReceivedSlice<H: Header, T: Item> {
    sample: Sample<ipc::Service, [T], H>,
}

impl<H: Header, T: Item> ReceivedSlice<H, T> {
    pub fn header(&self) -> &H {
        self.sample.user_header()
    }

    pub fn items(&self) -> &[T] {
        self.sample.payload()
    }
}

pub struct SliceSubscriber<H: Header, T: Item> {
    topic: String,
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, [T], H>,
    wake: Listener<ipc::Service>,
    /// Ports must not outlive their node.
    _node: Rc<Node<ipc::Service>>,
    validator: Validator<H, T>,
}

impl<H: Header, T: Item> SliceSubscriber<H, T> {
    pub fn new(bus: &Bus, topic: &str, validator: Validator<H, T>) -> Result<Self, BusError> {
        let (data, wake) = bus.names(topic)?;
        let port = service::<H, T>(bus, &data)?
            .subscriber_builder()
            .create()
            .map_err(|e| BusError::setup(format!("subscriber on {data}"), e))?;
        Ok(Self {
            topic: topic.to_owned(),
            port,
            wake: listener(bus, &wake)?,
            _node: bus.node.clone(),
            validator,
        })
    }

    pub fn try_recv(&mut self) -> Result<Option<ReceivedSlice<H, T>>, BusError> {
        receive_checked(&self.port, &self.topic, self.validator)
    }

    pub fn recv(&mut self, timeout: Duration) -> Result<ReceivedSlice<H, T>, BusError> {
        let Self { topic, port, wake, validator, .. } = self;
        wait_for(wake, topic, timeout, || receive_checked(port, topic, *validator))
    }
}

fn receive_checked<H: Header, T: Item>(
    port: &iceoryx2::port::subscriber::Subscriber<ipc::Service, [T], H>,
    topic: &str,
    validator: Validator<H, T>,
) -> Result<Option<ReceivedSlice<H, T>>, BusError> {
    let Some(sample) = port.receive().map_err(|e| BusError::transfer(topic, e))? else {
        return Ok(None);
    };
    if let Err(error) = validator(sample.user_header(), sample.payload()) {
        return Err(BusError::Rejected { topic: topic.to_owned(), error });
    }
    Ok(Some(ReceivedSlice { sample }))
}

#[cfg(test)]
mod tests {
    use core::mem::MaybeUninit;

    use super::SlotWriter;

    #[test]
    fn the_slot_writer_fills_front_to_back_and_refuses_past_the_end() {
        let mut slots = [MaybeUninit::<u32>::uninit(); 3];
        let mut w = SlotWriter { slots: &mut slots, written: 0 };
        assert!(w.push(7) && w.push(8) && w.push(9));
        assert!(!w.push(10));
        assert_eq!((w.written(), w.capacity()), (3, 3));
        // SAFETY: all three were written above.
        assert_eq!(slots.map(|s| unsafe { s.assume_init() }), [7, 8, 9]);
    }
}
