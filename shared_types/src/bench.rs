//! Messages of the transport benchmark (`gmipc bench transport`): a payload of u64 words with a
//! header stamped after the producer wrote it, and the receiver's reply with its own stamps.

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

use crate::validate::{Validate, ValidationError};

/// The largest benchmark payload: 4 MiB of u64 words.
pub const BENCH_MAX_WORDS: usize = (4 << 20) / 8;

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::BenchPing")]
pub struct BenchPing {
    pub seq: u64,
    /// CLOCK_MONOTONIC when the producer had written the payload, just before sending.
    pub written_ns: u64,
    pub words: u64,
    pub _reserved: u64,
}

impl BenchPing {
    pub fn validate_ping(&self, words: &[u64]) -> Result<(), ValidationError> {
        if self.words as usize != words.len() {
            return Err(ValidationError::new(
                "words",
                format!("header says {}, payload has {}", self.words, words.len()),
            ));
        }
        Ok(())
    }
}

#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Pod, Zeroable, ZeroCopySend)]
#[type_name("gmipc::BenchPong")]
pub struct BenchPong {
    pub seq: u64,
    /// When the receiver had the message (woken by the event, sample in hand).
    pub received_ns: u64,
    /// When it had read every word in place.
    pub read_ns: u64,
    /// Sum of the words, so the read cannot be optimised away and the data are checked.
    pub checksum: u64,
}

impl Validate for BenchPong {
    fn validate(&self) -> Result<(), ValidationError> {
        if self.read_ns < self.received_ns {
            return Err(ValidationError::new(
                "read_ns",
                format!("{} is before received_ns {}", self.read_ns, self.received_ns),
            ));
        }
        Ok(())
    }
}

/// Word `k` of message `seq`: what the producer writes and the receiver sums.
pub fn bench_word(seq: u64, k: usize) -> u64 {
    (seq << 32) ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
}
