//! The only crate in gmipc that talks to iceoryx2.
//!
//! A [`Bus`] is one iceoryx2 node of one run. It opens typed channels: a pub-sub service paired
//! with an event service, so a receiver sleeps in the kernel until the sender notifies it (no
//! sleep loops, no spinning). Receives take a deadline and run the message's validation before
//! the caller sees it. Opening a bus first removes what dead nodes (a stage killed with SIGKILL)
//! left behind, so the next start never trips over them.

mod bell;
mod error;
mod node;
mod pubsub;
mod slice;
pub mod stage;
mod wake;

pub use bell::{Bell, BellListener};
pub use error::BusError;
pub use node::{Bus, Cleanup};
pub use pubsub::{Publisher, Received, Subscriber};
pub use slice::{ReceivedSlice, SendStamps, SlicePublisher, SliceSubscriber, SlotWriter};
