//! One evaluation of each shipped fuzzy system (exact centroid), on inputs that cycle
//! through a fixed pseudo-random set so branch prediction sees realistic variety:
//! `fis_evaluate/<system>/evaluate` is what the controller runs (the closed-form kernel, for
//! these systems), `fis_evaluate/<system>/general` the general path on the same rows, side
//! by side in one run. Both are called through a function pointer, which the controller's
//! own calls are not: compare them with each other, not with a bench of another shape.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use omnifuzz_controller::fuzzy::{EvalError, Evaluation, Fis};
use rand::{RngExt, SeedableRng};

fn bench_fis(c: &mut Criterion) {
    let mut group = c.benchmark_group("fis_evaluate");
    for name in ["force", "angle", "angle-paper"] {
        let fis = Fis::from_file(format!("{}/fis/{name}.fis", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let rows: Vec<Vec<f64>> = (0..1024)
            .map(|_| fis.inputs.iter().map(|v| r.random_range(v.range.0..v.range.1)).collect())
            .collect();
        type Eval = fn(&Fis, &[f64], &mut [f64]) -> Result<Evaluation, EvalError>;
        let paths: [(&str, Eval); 2] = [("evaluate", Fis::evaluate), ("general", Fis::evaluate_general)];
        for (path, eval) in paths {
            let mut i = 0;
            let mut y = [0.0];
            group.bench_function(format!("{name}/{path}"), |b| {
                b.iter(|| {
                    i = (i + 1) & 1023;
                    eval(&fis, black_box(&rows[i]), &mut y).unwrap();
                    black_box(y[0])
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_fis);
criterion_main!(benches);
