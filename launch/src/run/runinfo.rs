//! run.json: where a run is on the bus, written into `--out` before the sim's first step, so a
//! client in any language can find the services from this file alone (README, "The bus as a
//! public interface"). Rewritten once the sim's pid is known.

use serde::Serialize;
use shared_types::limits::{
    BUS_BUFFER, BUS_HISTORY_SIZE, BUS_MAX_NODES, BUS_MAX_PUBLISHERS, BUS_MAX_SUBSCRIBERS,
};
use shared_types::services::{Topic, Wire, event_name, service_name};

#[derive(Debug, Serialize)]
pub struct RunInfo {
    pub run_id: String,
    /// "lockstep" or "realtime".
    pub mode: &'static str,
    pub scenario: String,
    pub seed: u64,
    /// The iceoryx2 service type every stage uses (`ipc::Service`: shared memory between
    /// processes) and the config: the default one.
    pub service_type: &'static str,
    pub services: Vec<ServiceInfo>,
    pub limits: Limits,
    pub stages: Vec<StageInfo>,
}

/// One publish-subscribe service and the event service that wakes its subscribers.
#[derive(Debug, Serialize)]
pub struct ServiceInfo {
    pub topic: &'static str,
    pub service: String,
    /// Notified (default event id) after every sample sent.
    pub event: String,
    pub publisher: &'static str,
    pub subscribers: &'static [&'static str],
    #[serde(flatten)]
    pub wire: Wire,
}

/// What every service is created with; a client opening one must not ask for more.
#[derive(Debug, Serialize)]
pub struct Limits {
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub subscriber_max_buffer_size: usize,
    pub max_nodes: usize,
    pub history_size: usize,
    pub event_max_notifiers: usize,
    pub event_max_listeners: usize,
}

#[derive(Debug, Serialize)]
pub struct StageInfo {
    pub name: String,
    /// Null until the stage has started (the sim, in the first version of the file).
    pub pid: Option<u32>,
    pub command: Vec<String>,
}

impl RunInfo {
    pub fn new(run_id: &str, realtime: bool, scenario: &str, seed: u64) -> Self {
        RunInfo {
            run_id: run_id.to_owned(),
            mode: if realtime { "realtime" } else { "lockstep" },
            scenario: scenario.to_owned(),
            seed,
            service_type: "ipc",
            services: Topic::ALL
                .iter()
                .map(|&t| {
                    let (publisher, subscribers) = t.ends();
                    ServiceInfo {
                        topic: t.as_str(),
                        service: service_name(run_id, t.as_str()),
                        event: event_name(run_id, t.as_str()),
                        publisher,
                        subscribers,
                        wire: t.wire(),
                    }
                })
                .collect(),
            limits: Limits {
                max_publishers: BUS_MAX_PUBLISHERS,
                max_subscribers: BUS_MAX_SUBSCRIBERS,
                subscriber_max_buffer_size: BUS_BUFFER,
                max_nodes: BUS_MAX_NODES,
                history_size: BUS_HISTORY_SIZE,
                event_max_notifiers: BUS_MAX_NODES,
                event_max_listeners: BUS_MAX_NODES,
            },
            stages: Vec::new(),
        }
    }
}
