use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use iceoryx2_bb_posix::signal::SignalHandler;
use shared_types::services::{check_run_id, event_name, service_name};

use crate::error::BusError;

/// How many dead nodes a start cleaned up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Cleanup {
    pub removed: u64,
    pub failed: u64,
}

/// One stage's connection to the bus of one run.
pub struct Bus {
    pub(crate) node: Rc<Node<ipc::Service>>,
    run_id: String,
    cleanup: Cleanup,
}

impl Bus {
    /// Creates the node `<run_id>/<stage>`, after removing the resources of dead nodes.
    pub fn open(run_id: &str, stage: &str) -> Result<Self, BusError> {
        check_run_id(run_id).map_err(|e| BusError::Setup { what: "bus".into(), detail: e })?;
        set_log_level_from_env_or(LogLevel::Error);
        let name = format!("{run_id}/{stage}");
        let name = NodeName::new(&name).map_err(|e| BusError::setup(format!("node name {stage:?}"), e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
            .create::<ipc::Service>()
            .map_err(|e| BusError::setup(format!("node {stage}"), e))?;
        // A process killed with SIGKILL leaves its ports registered in every service it used;
        // with one publisher allowed per topic, its successor could not start until they go.
        let state = node.blocking_cleanup_dead_nodes(Duration::from_millis(500));
        let cleanup = Cleanup { removed: state.cleanups, failed: state.failed_cleanups };
        Ok(Self { node: Rc::new(node), run_id: run_id.to_owned(), cleanup })
    }

    /// What the start cleaned up.
    pub fn cleanup(&self) -> Cleanup {
        self.cleanup
    }

    /// True once SIGINT or SIGTERM arrived.
    pub fn termination_requested(&self) -> bool {
        terminated()
    }

    /// Names of the nodes of `run_id` whose process died without cleaning up (and that no
    /// start has cleaned up since).
    pub fn dead_nodes(run_id: &str) -> Result<Vec<String>, BusError> {
        Self::nodes(run_id, false)
    }

    /// Names of the nodes of `run_id` whose process is alive (a run with that id is going on).
    pub fn live_nodes(run_id: &str) -> Result<Vec<String>, BusError> {
        Self::nodes(run_id, true)
    }

    fn nodes(run_id: &str, alive: bool) -> Result<Vec<String>, BusError> {
        let prefix = format!("{run_id}/");
        let mut found = Vec::new();
        Node::<ipc::Service>::list(Config::global_config(), |state| {
            let details = match (&state, alive) {
                (NodeState::Dead(view), false) => view.details().as_ref(),
                (NodeState::Alive(view), true) => view.details().as_ref(),
                _ => None,
            };
            if let Some(name) = details.map(|d| d.name().as_str().to_owned()) {
                if name.starts_with(&prefix) {
                    found.push(name);
                }
            }
            CallbackProgression::Continue
        })
        .map_err(|e| BusError::setup("node list", e))?;
        Ok(found)
    }

    pub(crate) fn names(&self, topic: &str) -> Result<(ServiceName, ServiceName), BusError> {
        let data = service_name(&self.run_id, topic);
        let wake = event_name(&self.run_id, topic);
        let data = ServiceName::new(&data).map_err(|e| BusError::setup(format!("service name {data}"), e))?;
        let wake = ServiceName::new(&wake).map_err(|e| BusError::setup(format!("service name {wake}"), e))?;
        Ok((data, wake))
    }
}

use shared_types::limits::{
    BUS_BUFFER, BUS_HISTORY_SIZE, BUS_MAX_NODES, BUS_MAX_PUBLISHERS, BUS_MAX_SUBSCRIBERS,
};

/// The limits every publish-subscribe service is created and opened with, fixed-size and slice
/// alike (shared_types::limits): a stage opening a service with other limits would be refused.
pub(crate) fn with_limits<P: core::fmt::Debug + IceoryxSend + ?Sized, H: core::fmt::Debug + ZeroCopySend>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service> {
    b.max_publishers(BUS_MAX_PUBLISHERS)
        .max_subscribers(BUS_MAX_SUBSCRIBERS)
        .subscriber_max_buffer_size(BUS_BUFFER)
        .max_nodes(BUS_MAX_NODES)
        .history_size(BUS_HISTORY_SIZE)
}

static TERMINATED: AtomicBool = AtomicBool::new(false);

/// True once SIGINT or SIGTERM arrived in this process. No system call: `Node::wait(ZERO)`,
/// used before, is a nanosleep that lasts the timer slack (about 58 us here), and it sat on
/// every receive's path. Latched, because iceoryx2's check resets the flag it reads.
pub(crate) fn terminated() -> bool {
    if TERMINATED.load(Ordering::Relaxed) {
        return true;
    }
    let now = SignalHandler::termination_requested();
    if now {
        TERMINATED.store(true, Ordering::Relaxed);
    }
    now
}
