//! One side of bench's raw measurements, as the hidden `omnifuzz raw-hop --side` runs it:
//! the sender or receiver of the raw hop ([`super::raw_hop`]), or one of the three
//! processes of the raw ring ([`super::raw_ring`]).

use anyhow::Context;
use omnifuzz_common::ipc::Loop;
use omnifuzz_common::signals::Termination;

use super::raw_hop::{self, HopReport, Side, SideOptions};
use super::raw_ring;

/// Runs one side until the run is over; writes its report.
pub fn run_side(o: &SideOptions, stop: &Termination) -> anyhow::Result<HopReport> {
    let name = o.side.names().1;
    let lp = Loop::open(&o.namespace, name)?;
    let report = match o.side {
        Side::Sender => raw_hop::send(&lp, o, stop)?,
        Side::Receiver => raw_hop::receive(&lp, o, stop)?,
        Side::RingPlant => raw_ring::plant(&lp, o, stop)?,
        Side::RingEstimator => raw_ring::estimator(&lp, o, stop)?,
        Side::RingController => raw_ring::controller(&lp, o, stop)?,
    };
    let p = o.out.join(format!("{name}.json"));
    std::fs::write(&p, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", p.display()))?;
    Ok(report)
}
