//! Service names. Every name carries the run id chosen by the launcher, so concurrent runs
//! (parallel tests, two users on one host) never see each other's data.

/// The pub-sub services of one control loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    PointCloud,
    Occupancy,
    Mixture,
    Command,
    Truth,
}

impl Topic {
    pub const ALL: [Topic; 5] =
        [Topic::PointCloud, Topic::Occupancy, Topic::Mixture, Topic::Command, Topic::Truth];

    pub fn as_str(self) -> &'static str {
        match self {
            Topic::PointCloud => "point_cloud",
            Topic::Occupancy => "occupancy",
            Topic::Mixture => "mixture",
            Topic::Command => "command",
            Topic::Truth => "truth",
        }
    }
}

/// How a type crosses the bus: its iceoryx2 type name (what both ends must agree on), size and
/// alignment in bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct WireType {
    pub type_name: &'static str,
    pub size: usize,
    pub alignment: usize,
}

impl WireType {
    pub fn of<T: iceoryx2::prelude::ZeroCopySend>() -> Self {
        // SAFETY: type_name only returns the name the type was declared with (#[type_name]).
        let type_name = unsafe { <T as iceoryx2::prelude::ZeroCopySend>::type_name() };
        Self { type_name, size: std::mem::size_of::<T>(), alignment: std::mem::align_of::<T>() }
    }
}

/// What a topic's service carries: a fixed payload, or a slice of `payload` items (its length
/// varies per sample) after a user header.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Wire {
    pub payload: WireType,
    /// True for slice payloads: a sample is `header` plus N items of `payload`.
    pub slice: bool,
    /// The user header; `()` (size 0) for a fixed payload.
    pub user_header: WireType,
}

impl Topic {
    /// The types of the topic's service, as the Rust stages create it.
    pub fn wire(self) -> Wire {
        use crate::messages::*;
        let (payload, slice, user_header) = match self {
            Topic::PointCloud => (WireType::of::<Point>(), true, WireType::of::<CloudHeader>()),
            Topic::Occupancy => (WireType::of::<u8>(), true, WireType::of::<OccupancyHeader>()),
            Topic::Mixture => (WireType::of::<Mixture>(), false, WireType::of::<()>()),
            Topic::Command => (WireType::of::<Command>(), false, WireType::of::<()>()),
            Topic::Truth => (WireType::of::<Point2>(), true, WireType::of::<TruthHeader>()),
        };
        Wire { payload, slice, user_header }
    }

    /// Which stage publishes it and which subscribe (the truth goes to an ipc stage that asks
    /// for it: the oracle).
    pub fn ends(self) -> (&'static str, &'static [&'static str]) {
        match self {
            Topic::PointCloud => ("sim", &["perception"]),
            Topic::Occupancy => ("perception", &["ipc"]),
            Topic::Mixture => ("ipc", &["planner"]),
            Topic::Command => ("planner", &["sim"]),
            Topic::Truth => ("sim", &["ipc"]),
        }
    }
}

/// A run id: 1-64 characters of `[A-Za-z0-9_-]`, so it is safe inside an iceoryx2 service name
/// and a file name.
pub fn check_run_id(run_id: &str) -> Result<(), String> {
    if run_id.is_empty() || run_id.len() > 64 {
        return Err(format!("run id {run_id:?} must be 1 to 64 characters long"));
    }
    if let Some(c) = run_id.chars().find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '-')) {
        return Err(format!("run id {run_id:?} contains {c:?}; only A-Z, a-z, 0-9, '_' and '-' are allowed"));
    }
    Ok(())
}

/// `gmipc/<run_id>/<topic>`: the pub-sub service of a topic in one run.
pub fn service_name(run_id: &str, topic: &str) -> String {
    format!("gmipc/{run_id}/{topic}")
}

/// The event service paired with a pub-sub service, used for wake-ups.
pub fn event_name(run_id: &str, topic: &str) -> String {
    format!("gmipc/{run_id}/{topic}/wake")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_checked() {
        assert!(check_run_id("test-42_a").is_ok());
        assert!(check_run_id("").is_err());
        assert!(check_run_id("a/b").unwrap_err().contains("'/'"));
        assert!(check_run_id(&"x".repeat(65)).is_err());
    }

    #[test]
    fn wire_types_carry_the_declared_type_names() {
        let w = Topic::PointCloud.wire();
        assert_eq!((w.payload.type_name, w.payload.size, w.slice), ("gmipc::Point", 16, true));
        assert_eq!(w.user_header.type_name, "gmipc::CloudHeader");
        assert_eq!(Topic::Occupancy.wire().payload.type_name, "u8");
        let m = Topic::Mixture.wire();
        assert_eq!(
            (m.payload.type_name, m.slice, m.user_header.type_name, m.user_header.size),
            ("gmipc::Mixture", false, "()", 0)
        );
        assert_eq!(m.payload.size, std::mem::size_of::<crate::Mixture>());
    }

    #[test]
    fn names_are_prefixed_by_run() {
        assert_eq!(service_name("r1", Topic::Mixture.as_str()), "gmipc/r1/mixture");
        assert_eq!(event_name("r1", "mixture"), "gmipc/r1/mixture/wake");
        assert_ne!(service_name("r1", "command"), service_name("r2", "command"));
    }
}
