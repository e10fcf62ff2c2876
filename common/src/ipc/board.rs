//! The launcher's [`RosterBoard`]: it creates every service of its namespace before any
//! child starts, and publishes who fills each role.

use iceoryx2::port::publisher::Publisher;
use iceoryx2::service::port_factory::publish_subscribe as ps;

use crate::mode::Role;
use crate::roster::{Roster, Trust};

use super::error::{IpcError, holders, ice};
use super::flavour::Service;
use super::loops::Loop;
use super::service::{Access, check_namespace, cleanup_dead_nodes};
use super::trust::{ROSTER, roster_service};

/// The launcher's hold on its namespace: every service of the loop, created by it before
/// any child starts (a namespace where any exists, or where a live node is named, is
/// refused), and the roster it alone publishes. Dropped at the end of the run.
pub struct RosterBoard {
    pub(super) publisher: Publisher<Service, Roster, ()>,
    pub(super) roster: Roster,
    pub(super) _service: ps::PortFactory<Service, Roster, ()>,
    // Last: the services live while a node holds them.
    pub(super) _loop: Loop<Service>,
}

impl RosterBoard {
    /// Creates `namespace`'s services for a run of this process, every role vacant.
    pub fn establish(namespace: &str) -> Result<RosterBoard, IpcError> {
        check_namespace(namespace)?;
        cleanup_dead_nodes();
        let launcher = std::process::id();
        let here = holders(namespace);
        if !here.is_empty() {
            return Err(IpcError::Occupied {
                namespace: namespace.to_string(),
                what: "live nodes are named in it".into(),
                holders: here.join(", "),
            });
        }
        let node = super::node_of::<Service>(namespace, "launcher")?;
        let service = roster_service(&node, namespace, Access::Create)?;
        let lp = Loop::on_node(node, namespace, Trust::Roster { launcher }, Access::Create)?;
        let publisher =
            service.publisher_builder().create().map_err(ice(format!("{namespace}/{ROSTER} publisher")))?;
        let board = RosterBoard { publisher, roster: Roster::new(launcher), _service: service, _loop: lp };
        board.publish()?;
        Ok(board)
    }

    /// Says that `pid` fills `role` (0: the role is vacant, between a death and a restart).
    pub fn assign(&mut self, role: Role, pid: u32) -> Result<(), IpcError> {
        self.roster = self.roster.with(role, pid);
        self.publish()
    }

    /// Hands the roster to processes that subscribed since the last call: iceoryx2's
    /// publisher delivers its history to a new subscriber only when it looks at its
    /// connections, so the launcher looks on every turn of its supervising loop.
    pub fn refresh(&self) {
        use iceoryx2::port::update_connections::UpdateConnections;
        let _ = self.publisher.update_connections();
    }

    fn publish(&self) -> Result<(), IpcError> {
        let sample = self.publisher.loan_uninit().map_err(ice("loan"))?;
        sample.write_payload(self.roster).send().map_err(ice("send the roster"))?;
        Ok(())
    }
}
