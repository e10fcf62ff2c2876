//! One `SensorFrame` through iceoryx2 within one process: publish (loan, write, send)
//! and receive, with and without the event round trip (notify + the listener's drain)
//! that wakes a receiver in the loop. The cost a hop adds before any wake-up.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use omnifuzz_common::ipc::{Loop, publish};
use omnifuzz_common::messages::SensorFrame;

fn bench_ipc(c: &mut Criterion) {
    omnifuzz::init_tracing();
    let lp = Loop::open(&format!("bench-ipc-{}", std::process::id()), "bench").unwrap();
    let publisher = lp.sensor_publisher().unwrap();
    let subscriber = lp.sensor_subscriber().unwrap();
    let notifier = lp.sensor_notifier().unwrap();
    let listener = lp.sensor_listener().unwrap();
    let mut frame = SensorFrame::default();
    c.bench_function("sensor_frame_publish_receive", |b| {
        b.iter(|| {
            frame.cycle += 1;
            publish(&publisher, frame).unwrap();
            let s = subscriber.receive().unwrap().expect("the frame just sent");
            black_box(s.cycle)
        })
    });
    c.bench_function("sensor_frame_publish_notify_receive", |b| {
        b.iter(|| {
            frame.cycle += 1;
            publish(&publisher, frame).unwrap();
            notifier.notify().unwrap();
            listener.try_wait(|_| {}).unwrap();
            let s = subscriber.receive().unwrap().expect("the frame just sent");
            black_box(s.cycle)
        })
    });
}

criterion_group!(benches, bench_ipc);
criterion_main!(benches);
