//! The iceoryx2 service flavours the loop runs on.

use iceoryx2::prelude::*;

/// The iceoryx2 service flavour of the loop (inter-process, shared memory).
pub type Service = ipc::Service;

/// The same services with thread-safe ports, for a process that publishes from another
/// thread than the one that made the port (the bridge, from zenoh's callbacks). It differs
/// from [`Service`] only in how a port guards its own reference counts, so the two meet in
/// the same shared memory.
pub type ThreadsafeService = ipc_threadsafe::Service;

/// What `Topic`, `Outbox`, `Inbox` and `Loop` are generic over: an iceoryx2
/// inter-process service flavour ([`Service`] by default).
pub trait Flavour: iceoryx2::service::Service {}
impl Flavour for Service {}
impl Flavour for ThreadsafeService {}
