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
    fn names_are_prefixed_by_run() {
        assert_eq!(service_name("r1", Topic::Mixture.as_str()), "gmipc/r1/mixture");
        assert_eq!(event_name("r1", "mixture"), "gmipc/r1/mixture/wake");
        assert_ne!(service_name("r1", "command"), service_name("r2", "command"));
    }
}
