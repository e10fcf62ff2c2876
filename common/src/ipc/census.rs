//! Which loops this host runs now: every omnifuzz namespace with services in shared
//! memory, its services and the live processes attached to them — what `omnifuzz list`
//! prints, read without opening or creating anything.

use std::collections::BTreeMap;

use iceoryx2::prelude::*;

use super::error::node_pid;
use super::flavour::Service;

/// One namespace's services and the processes on them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct NamespaceCensus {
    /// The namespace (`run --namespace`, or `omnifuzz-<pid>`).
    pub namespace: String,
    /// Its services, without the namespace (`sensor`, `estimate`, `command`, `roster`…).
    pub services: Vec<String>,
    /// The live processes attached: `(pid, node name)`, each once.
    pub processes: Vec<(u32, String)>,
}

/// Every namespace with at least one service, sorted by name.
pub fn census() -> Vec<NamespaceCensus> {
    use iceoryx2::node::NodeView;
    let config = iceoryx2::config::Config::global_config();
    let mut by_ns: BTreeMap<String, NamespaceCensus> = BTreeMap::new();
    let _ = <Service as iceoryx2::service::Service>::list(config, |s| {
        let name = s.static_details.name().to_string();
        let Some((ns, topic)) = name.split_once('/') else { return CallbackProgression::Continue };
        let entry = by_ns
            .entry(ns.to_string())
            .or_insert_with(|| NamespaceCensus { namespace: ns.to_string(), ..Default::default() });
        if !entry.services.iter().any(|t| t == topic) {
            entry.services.push(topic.to_string());
        }
        if let Some(d) = &s.dynamic_details {
            for n in &d.nodes {
                if let NodeState::Alive(v) = n {
                    let who = (
                        node_pid::<Service>(v.id()).unwrap_or(0),
                        v.details().as_ref().map(|d| d.name().to_string()).unwrap_or_default(),
                    );
                    if !entry.processes.contains(&who) {
                        entry.processes.push(who);
                    }
                }
            }
        }
        CallbackProgression::Continue
    });
    let mut out: Vec<NamespaceCensus> = by_ns.into_values().collect();
    for c in &mut out {
        c.services.sort();
        c.processes.sort();
    }
    out
}
