//! One `SensorFrame` through iceoryx2 within one process, as a loop hop makes it: stamp,
//! publish (loan, write, send) and notify, then the listener's drain and the receive.
//! The cost a hop adds before any wake-up.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use omnifuzz_common::ipc::{Loop, Wakeable};
use omnifuzz_common::messages::SensorFrame;

fn bench_ipc(c: &mut Criterion) {
    omnifuzz::init_process();
    let lp = Loop::open(&format!("bench-ipc-{}", std::process::id()), "bench").unwrap();
    let outbox = lp.sensor.outbox().unwrap();
    let inbox = lp.sensor.inbox().unwrap();
    let mut frame = SensorFrame::default();
    // What a hop costs in one process: the outbox stamps, publishes and notifies; the
    // receiver drains the event and takes the frame.
    c.bench_function("sensor_frame_send_receive", |b| {
        b.iter(|| {
            frame.cycle += 1;
            outbox.send(frame).unwrap();
            inbox.listener().try_wait(|_| {}).unwrap();
            let d = inbox.receive().unwrap().expect("the frame just sent");
            black_box(d.message.cycle)
        })
    });
}

criterion_group!(benches, bench_ipc);
criterion_main!(benches);
