//! Behaviour of the Mamdani engine: exactness of the closed-form centroid, every
//! defuzzifier on hand-computed sets, the `.fis` round trip, and the shipped systems.

use crate::common::*;
use omnifuzz_controller::fuzzy::Fis;
use rand::RngExt;

fn eval1(fis: &Fis, x: &[f64]) -> f64 {
    let mut y = [0.0];
    fis.evaluate(x, &mut y).unwrap();
    y[0]
}

#[test]
fn exact_centroid_matches_a_million_point_integral_on_the_shipped_systems() {
    let mut r = rng(1);
    for name in SHIPPED {
        let fis = shipped(name);
        let (lo, hi) = fis.outputs[0].range;
        for _ in 0..40 {
            let x = random_inputs(&fis, &mut r);
            let exact = eval1(&fis, &x);
            let sampled = sampled_centroid(&fis, &x, 0, 1_000_000).expect("shipped systems always fire");
            assert!(
                (exact - sampled).abs() <= 1e-6 * (hi - lo),
                "{name} at {x:?}: exact {exact}, sampled {sampled}"
            );
        }
    }
}

/// The closed-form centroid against a million-point integral on 15 random
/// piecewise-linear systems of one implication/aggregation pair, 5 inputs each. One test per
/// pair (each with its own seed) so the harness runs them side by side.
fn exact_centroid_matches_sampling_on_random_systems(imp: &str, agg: &str, seed: u64) {
    let mut r = rng(seed);
    for _ in 0..15 {
        let fis = Fis::from_fis_str(&random_fis_text(&mut r, imp, agg, false), "random").unwrap();
        let (lo, hi) = fis.outputs[0].range;
        for _ in 0..5 {
            let x = random_inputs(&fis, &mut r);
            let mut y = [0.0];
            let rep = fis.evaluate(&x, &mut y).unwrap();
            match sampled_centroid(&fis, &x, 0, 1_000_000) {
                Some(s) => {
                    assert!(!rep.defaulted(0));
                    assert!(
                        (y[0] - s).abs() <= 1e-6 * (hi - lo),
                        "{imp}/{agg} {x:?}: {} vs {s}\n{}",
                        y[0],
                        fis.to_fis_string()
                    );
                }
                None => assert!(rep.defaulted(0) && y[0] == 0.5 * (lo + hi)),
            }
        }
    }
}

#[test]
fn exact_centroid_matches_sampling_on_random_min_max_systems() {
    exact_centroid_matches_sampling_on_random_systems("min", "max", 2);
}

#[test]
fn exact_centroid_matches_sampling_on_random_prod_max_systems() {
    exact_centroid_matches_sampling_on_random_systems("prod", "max", 21);
}

#[test]
fn exact_centroid_matches_sampling_on_random_min_sum_systems() {
    exact_centroid_matches_sampling_on_random_systems("min", "sum", 22);
}

#[test]
fn exact_centroid_matches_sampling_on_random_prod_sum_systems() {
    exact_centroid_matches_sampling_on_random_systems("prod", "sum", 23);
}

#[test]
fn sampled_fallback_stays_within_its_stated_error() {
    // Gaussian output sets and probor aggregation take the sampled path.
    let mut r = rng(3);
    for (imp, agg, smooth) in [("min", "max", true), ("min", "probor", false), ("prod", "probor", true)] {
        for _ in 0..10 {
            let fis = Fis::from_fis_str(&random_fis_text(&mut r, imp, agg, smooth), "random").unwrap();
            let (lo, hi) = fis.outputs[0].range;
            let x = random_inputs(&fis, &mut r);
            if let Some(s) = sampled_centroid(&fis, &x, 0, 1_000_000) {
                let y = eval1(&fis, &x);
                assert!((y - s).abs() <= 1e-6 * (hi - lo), "{imp}/{agg}: {y} vs {s}");
            }
        }
    }
}

/// A one-input system whose rules fire with exactly their weights (the input's only term
/// is 1 everywhere), so output sets can be shaped by hand.
fn hand_system(
    out_range: (f64, f64),
    out_terms: &[(&str, &str)],
    rules: &[(i32, f64)],
    imp: &str,
    agg: &str,
    defuzz: &str,
) -> Fis {
    let mut s = format!(
        "[System]\nName='hand'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules={}\nAndMethod='min'\n\
         OrMethod='max'\nImpMethod='{imp}'\nAggMethod='{agg}'\nDefuzzMethod='{defuzz}'\n\n\
         [Input1]\nName='x'\nRange=[0 1]\nNumMFs=2\nMF1='all':'trapmf',[0 0 1 1]\nMF2='none':'trimf',[5 6 7]\n\n\
         [Output1]\nName='y'\nRange=[{} {}]\nNumMFs={}\n",
        rules.len(),
        out_range.0,
        out_range.1,
        out_terms.len()
    );
    for (k, (n, mf)) in out_terms.iter().enumerate() {
        s += &format!("MF{}='{n}':{mf}\n", k + 1);
    }
    s += "\n[Rules]\n";
    for (c, w) in rules {
        s += &format!("1, {c} ({w}) : 1\n");
    }
    Fis::from_fis_str(&s, "hand").unwrap()
}

const AB: [(&str, &str); 2] = [("A", "'trimf',[0 1 2]"), ("B", "'trimf',[2 3 4]")];

#[test]
fn centroid_of_a_triangle_and_a_clipped_triangle() {
    // A (area 1, centre 1) plus B clipped at 0.5 (a trapezoid of area 0.75, centre 3).
    let f = hand_system((0.0, 4.0), &AB, &[(1, 1.0), (2, 0.5)], "min", "max", "centroid");
    assert!((eval1(&f, &[0.5]) - 3.25 / 1.75).abs() < 1e-14);
}

#[test]
fn bisector_splits_the_area_in_half() {
    // Same set, total area 1.75: half is 0.875 = 1 - (2-y)²/2 on A's falling edge → y = 1.5.
    let f = hand_system((0.0, 4.0), &AB, &[(1, 1.0), (2, 0.5)], "min", "max", "bisector");
    assert!((eval1(&f, &[0.5]) - 1.5).abs() < 1e-12);
}

#[test]
fn maxima_defuzzifiers_on_two_plateaus() {
    // Both clipped at 0.5: plateaus [0.5, 1.5] and [2.5, 3.5].
    let rules = [(1, 0.5), (2, 0.5)];
    let som = hand_system((0.0, 4.0), &AB, &rules, "min", "max", "som");
    let lom = hand_system((0.0, 4.0), &AB, &rules, "min", "max", "lom");
    let mom = hand_system((0.0, 4.0), &AB, &rules, "min", "max", "mom");
    assert!((eval1(&som, &[0.5]) - 0.5).abs() < 1e-12);
    assert!((eval1(&lom, &[0.5]) - 3.5).abs() < 1e-12);
    assert!((eval1(&mom, &[0.5]) - 2.0).abs() < 1e-12);
    // One unclipped peak: all three are the peak.
    let peak = hand_system((0.0, 4.0), &AB, &[(1, 1.0), (2, 0.5)], "min", "max", "mom");
    assert!((eval1(&peak, &[0.5]) - 1.0).abs() < 1e-12);
}

#[test]
fn prod_implication_scales_instead_of_clipping() {
    // A scaled by 0.5 (area 0.5, centre 1), B whole (area 1, centre 3).
    let f = hand_system((0.0, 4.0), &AB, &[(1, 0.5), (2, 1.0)], "prod", "max", "centroid");
    assert!((eval1(&f, &[0.5]) - 3.5 / 1.5).abs() < 1e-14);
}

#[test]
fn sum_aggregation_adds_overlapping_sets() {
    let terms = [("A", "'trimf',[0 1 2]"), ("B", "'trimf',[1 2 3]")];
    let f = hand_system((0.0, 3.0), &terms, &[(1, 1.0), (2, 1.0)], "min", "sum", "centroid");
    assert!((eval1(&f, &[0.5]) - 1.5).abs() < 1e-14);
    // Under max the overlap counts once: area 2 - 0.25, still centred at 1.5 by symmetry.
    let g = hand_system((0.0, 3.0), &terms, &[(1, 1.0), (2, 1.0)], "min", "max", "centroid");
    assert!((eval1(&g, &[0.5]) - 1.5).abs() < 1e-14);
}

#[test]
fn not_on_a_consequent_uses_the_complement() {
    // NOT A on [0, 4]: a V on [0, 2] (area 1, moment 1) and 1 on [2, 4] (area 2, moment 6).
    let f = hand_system((0.0, 4.0), &AB, &[(-1, 1.0)], "min", "max", "centroid");
    assert!((eval1(&f, &[0.5]) - 7.0 / 3.0).abs() < 1e-14);
}

#[test]
fn not_on_an_antecedent_and_or_rules() {
    let text = "[System]\nName='n'\nType='mamdani'\nNumInputs=2\nNumOutputs=1\nNumRules=2\nAndMethod='min'\n\
        OrMethod='probor'\nImpMethod='prod'\nAggMethod='max'\nDefuzzMethod='centroid'\n\
        [Input1]\nName='a'\nRange=[0 1]\nNumMFs=1\nMF1='hi':'trimf',[0 1 1]\n\
        [Input2]\nName='b'\nRange=[0 1]\nNumMFs=1\nMF1='hi':'trimf',[0 1 1]\n\
        [Output1]\nName='y'\nRange=[0 4]\nNumMFs=2\nMF1='A':'trimf',[0 1 2]\nMF2='B':'trimf',[2 3 4]\n\
        [Rules]\n-1 0, 1 (1) : 1\n1 1, 2 (1) : 2\n";
    let f = Fis::from_fis_str(text, "n").unwrap();
    // a = 0.25, b = 0.5: rule 1 fires NOT 0.25 = 0.75; rule 2 fires 0.25 ⊕ 0.5 = 0.625.
    let want = (0.75 * 1.0 + 0.625 * 3.0) / (0.75 + 0.625);
    assert!((eval1(&f, &[0.25, 0.5]) - want).abs() < 1e-14);
}

#[test]
fn no_rule_fired_gives_the_midpoint_and_says_so() {
    let text = "[System]\nName='n'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules=1\nAndMethod='min'\n\
        OrMethod='max'\nImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n\
        [Input1]\nName='x'\nRange=[0 10]\nNumMFs=1\nMF1='mid':'trimf',[4 5 6]\n\
        [Output1]\nName='y'\nRange=[-2 8]\nNumMFs=1\nMF1='A':'trimf',[0 1 2]\n[Rules]\n1, 1 (1) : 1\n";
    let f = Fis::from_fis_str(text, "n").unwrap();
    let mut y = [0.0];
    let rep = f.evaluate(&[1.0], &mut y).unwrap();
    assert!(rep.defaulted(0));
    assert_eq!(y[0], 3.0);
    let rep = f.evaluate(&[5.0], &mut y).unwrap();
    assert!(!rep.defaulted(0));
    assert!((y[0] - 1.0).abs() < 1e-14);
}

#[test]
fn inputs_outside_the_range_are_clamped() {
    let force = shipped("force.fis");
    assert_eq!(eval1(&force, &[1e6, 10.0]), eval1(&force, &[10.0, 10.0]));
    assert_eq!(eval1(&force, &[-3.0, 10.0]), eval1(&force, &[0.0, 10.0]));
    assert_eq!(eval1(&force, &[0.2, -1e9]), eval1(&force, &[0.2, -10.0]));
}

#[test]
fn bad_evaluation_arguments_are_errors() {
    let force = shipped("force.fis");
    let mut y = [0.0];
    assert!(force.evaluate(&[f64::NAN, 0.0], &mut y).is_err());
    assert!(force.evaluate(&[1.0], &mut y).is_err());
    assert!(force.evaluate(&[1.0, 2.0, 3.0], &mut y).is_err());
    assert!(force.evaluate(&[1.0, 2.0], &mut []).is_err());
}

#[test]
fn fis_write_then_read_is_identical() {
    let mut r = rng(4);
    let mut systems: Vec<Fis> = SHIPPED.iter().map(|n| shipped(n)).collect();
    for _ in 0..20 {
        systems.push(Fis::from_fis_str(&random_fis_text(&mut r, "min", "max", true), "random").unwrap());
    }
    for fis in systems {
        let again = Fis::from_fis_str(&fis.to_fis_string(), "written").unwrap();
        assert_eq!(fis, again);
        for _ in 0..50 {
            let x = random_inputs(&fis, &mut r);
            assert_eq!(eval1(&fis, &x).to_bits(), eval1(&again, &x).to_bits());
        }
    }
}

#[test]
fn shipped_files_are_what_the_writer_writes() {
    for name in SHIPPED {
        assert_eq!(shipped(name).to_fis_string(), shipped_text(name), "{name} is not in canonical form");
    }
}

#[test]
fn force_is_zero_at_the_target_and_grows_with_distance() {
    for (name, free) in [("force.fis", &[10.0][..]), ("force-v1.fis", &[][..])] {
        let force = shipped(name);
        let f = |r2: f64| eval1(&force, &[&[r2][..], free].concat());
        assert_eq!(f(0.0), 0.0, "{name}");
        let mut prev = 0.0;
        for i in 0..=4000 {
            let y = f(i as f64 * 0.0025);
            assert!(y >= prev - 1e-12, "{name}: F fell from {prev} to {y} at R2 = {}", i as f64 * 0.0025);
            prev = y;
        }
        // Gentle near the target: the slope at 0 bounds the closed-loop stiffness.
        assert!(f(0.01) < 0.2, "{name}");
        assert!(f(10.0) > 13.0, "{name}");
    }
}

#[test]
fn force_stays_up_while_the_obstacle_is_near() {
    // With the obstacle near (R12 in N) a robot at or creeping up to its target keeps enough
    // force to get out of the way; with it far the force is the free one. Fully near, never
    // less; in between, min-AND clips the free rule a little lower than its own R2 term
    // (measured: under 0.5 N).
    let force = shipped("force.fis");
    assert!(eval1(&force, &[0.0, -5.0]) > 3.0);
    assert!(eval1(&force, &[0.3, -5.0]) > 7.0);
    for i in 0..=400 {
        let r2 = i as f64 * 0.025;
        let free = eval1(&force, &[r2, 10.0]);
        assert!(eval1(&force, &[r2, -5.0]) >= free - 1e-12, "R2 {r2}");
        for r12 in [0.5, 1.0, 1.5] {
            assert!(eval1(&force, &[r2, r12]) >= free - 0.5, "R2 {r2} R12 {r12}");
        }
    }
}

#[test]
fn angle_systems_are_mirror_symmetric() {
    // Mirroring the world left↔right mirrors the steering: α(-θ1, -θ2, R12) = -α(θ1, θ2, R12),
    // away from ±π, where the behind-sets meet.
    let mut r = rng(5);
    for name in ["angle.fis", "angle-paper.fis", "angle-swapped.fis", "angle-v1.fis"] {
        let fis = shipped(name);
        for _ in 0..500 {
            let t1 = r.random_range(-3.0..3.0);
            let t2 = r.random_range(-3.0..3.0);
            let d = r.random_range(-10.0..10.0);
            let a = eval1(&fis, &[t1, t2, d]);
            let b = eval1(&fis, &[-t1, -t2, d]);
            assert!((a + b).abs() < 1e-9, "{name} at ({t1}, {t2}, {d}): {a} vs {b}");
        }
    }
}

#[test]
fn corrected_angle_system_leaves_a_near_obstacles_path_the_literal_one_goes_straight() {
    let mine = shipped("angle.fis");
    let paper = shipped("angle-paper.fis");
    let ahead_left = std::f64::consts::FRAC_PI_4;
    // Target dead ahead, the obstacle's closest approach ahead-left and near: θ1 is taken
    // where the obstacle will be (up to 3 s ahead), so it is still coming from the left
    // and the robot turns left, behind it (fis/README.md); the literal table holds course.
    assert!(eval1(&mine, &[ahead_left, 0.0, -3.0]) > 0.5, "corrected system must pass behind");
    assert_eq!(eval1(&paper, &[ahead_left, 0.0, -3.0]), 0.0);
    // Target ahead-right, obstacle ahead-left and near: away from it, to the right.
    assert!(eval1(&mine, &[ahead_left, -ahead_left, -3.0]) < -0.5);
    // Obstacle behind-left and near, target ahead-left: never turn back into it.
    assert!(eval1(&mine, &[3.0 * ahead_left, ahead_left, -3.0]) < -0.5);
    // Obstacle far beyond the target: both just seek the target.
    assert!(eval1(&mine, &[ahead_left, 0.0, 8.0]).abs() < 1e-12);
    // Target ahead-left, nothing near: steer towards it.
    assert!(eval1(&mine, &[-2.5, 0.5, 8.0]) > 0.3);
}

#[test]
fn shipped_angle_system_always_fires() {
    let mut r = rng(6);
    let fis = shipped("angle.fis");
    let mut y = [0.0];
    for _ in 0..1000 {
        let x = random_inputs(&fis, &mut r);
        assert!(!fis.evaluate(&x, &mut y).unwrap().any_defaulted(), "{x:?}");
    }
}

/// `evaluate` fires only the rules its active terms select and walks only the fired terms'
/// breakpoints; `evaluate_reference` fires every rule over every vertex. They must agree
/// (to rounding) on every operator combination, every defuzzifier, NOT and OR rules, and
/// on the same systems with every clause made plain so that the index does all the work.
/// The indexed evaluation (`Fis::evaluate`) against the plain one (`evaluate_reference`)
/// under every defuzzifier, 100 random inputs each, on `systems`; returns how many were
/// compared.
fn indexed_is_reference(systems: Vec<(String, omnifuzz_controller::fuzzy::FisSpec)>, seed: u64) -> usize {
    use omnifuzz_controller::fuzzy::{Defuzzification, FisSpec};
    let mut r = rng(seed);
    let methods = [
        Defuzzification::Centroid,
        Defuzzification::Bisector,
        Defuzzification::MeanOfMaximum,
        Defuzzification::SmallestOfMaximum,
        Defuzzification::LargestOfMaximum,
    ];
    let mut compared = 0;
    for (name, spec) in systems {
        for method in methods {
            let fis = Fis::compile(FisSpec { defuzzification: method, ..spec.clone() }).unwrap();
            let (lo, hi) = fis.outputs[0].range;
            for _ in 0..100 {
                let x = random_inputs(&fis, &mut r);
                let (mut fast, mut slow) = ([f64::NAN], [f64::NAN]);
                let a = fis.evaluate(&x, &mut fast).unwrap();
                let b = fis.evaluate_reference(&x, &mut slow).unwrap();
                assert_eq!(a, b, "{name} {method:?} at {x:?}: one defaulted, the other not");
                // The maxima defuzzifiers take a top "within 10⁻⁹" to absorb rounding; on a
                // top that slopes by less than that, the walks' different breakpoints may
                // pick different points of it. Both must then be maxima.
                let both_maxima =
                    method != Defuzzification::Centroid && method != Defuzzification::Bisector && {
                        let s = reference_strengths(&fis, &x);
                        let (mf, ms) =
                            (reference_mu(&fis, &s, 0, fast[0]), reference_mu(&fis, &s, 0, slow[0]));
                        (mf - ms).abs() <= 1e-9 * mf.max(ms)
                    };
                assert!(
                    both_maxima || (fast[0] - slow[0]).abs() <= 1e-12 * (hi - lo),
                    "{name} {method:?} at {x:?}: indexed {}, reference {}",
                    fast[0],
                    slow[0]
                );
                compared += 1;
            }
        }
    }
    compared
}

/// 12 random systems of one implication/aggregation pair (every fourth with smooth output
/// sets), each also as a "plain" copy (AND rules, no NOT), against the reference. One test
/// per pair, each with its own seed, so the harness runs them side by side.
fn indexed_is_reference_on_random_systems(imp: &str, agg: &str, seed: u64) {
    let mut r = rng(seed);
    let mut systems = Vec::new();
    for k in 0..12 {
        let fis = Fis::from_fis_str(&random_fis_text(&mut r, imp, agg, k % 4 == 3), "random").unwrap();
        let mut plain = fis.spec().clone();
        for rule in plain.rules.iter_mut() {
            rule.antecedent.iter_mut().for_each(|i| *i = i.abs());
            rule.consequent.iter_mut().for_each(|i| *i = i.abs());
            rule.connective = omnifuzz_controller::fuzzy::Connective::And;
        }
        systems.push((format!("{imp}/{agg} #{k}"), fis.spec().clone()));
        systems.push((format!("{imp}/{agg} #{k} plain"), plain));
    }
    assert_eq!(indexed_is_reference(systems, seed + 100), 24 * 5 * 100);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_the_shipped_systems() {
    let systems = SHIPPED.iter().map(|n| (n.to_string(), shipped(n).spec().clone())).collect();
    assert_eq!(indexed_is_reference(systems, 9), SHIPPED.len() * 5 * 100);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_random_min_max_systems() {
    indexed_is_reference_on_random_systems("min", "max", 9);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_random_prod_max_systems() {
    indexed_is_reference_on_random_systems("prod", "max", 91);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_random_min_sum_systems() {
    indexed_is_reference_on_random_systems("min", "sum", 92);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_random_prod_sum_systems() {
    indexed_is_reference_on_random_systems("prod", "sum", 93);
}

#[test]
fn the_indexed_evaluation_is_the_reference_one_on_random_min_probor_systems() {
    indexed_is_reference_on_random_systems("min", "probor", 94);
}

/// A random system the closed-form kernel takes: min–max–centroid, plain AND rules over
/// random piecewise-linear input terms, and per output a random run of trapezoids and
/// triangles each overlapping its neighbours edge on edge (vertical edges, gaps, shoulders
/// past the range and windows that cut a tent all included), one or two outputs.
fn random_kernel_fis_text(r: &mut rand_chacha::ChaCha8Rng) -> String {
    let ni = r.random_range(1..=4usize);
    let no = r.random_range(1..=2usize);
    let terms_in: Vec<usize> = (0..ni).map(|_| r.random_range(1..=5usize)).collect();
    let terms_out: Vec<usize> = (0..no).map(|_| r.random_range(1..=7usize)).collect();
    let nr = r.random_range(1..=64usize);
    let mut s = format!(
        "[System]\nName='kernel'\nType='mamdani'\nNumInputs={ni}\nNumOutputs={no}\nNumRules={nr}\n\
         AndMethod='min'\nOrMethod='max'\nImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n"
    );
    for (i, &nt) in terms_in.iter().enumerate() {
        s += &format!("\n[Input{}]\nName='in{}'\nRange=[0 1]\nNumMFs={nt}\n", i + 1, i + 1);
        for t in 0..nt {
            let mut p: Vec<f64> = (0..4).map(|_| r.random_range(-0.1..1.1)).collect();
            p.sort_by(f64::total_cmp);
            s += &format!("MF{}='t{}':'trapmf',[{} {} {} {}]\n", t + 1, t + 1, p[0], p[1], p[2], p[3]);
        }
    }
    for (o, &nt) in terms_out.iter().enumerate() {
        let (lo, hi) = (r.random_range(-10.0..0.0), r.random_range(0.5..10.0));
        let step = (hi - lo) / nt as f64;
        // Usually a positive step, sometimes none: vertical edges and triangles.
        // A falling edge, vertical or not, but never a term of no width.
        let end = |r: &mut rand_chacha::ChaCha8Rng, a: f64, c: f64| {
            let d = c + if r.random_bool(0.2) { 0.0 } else { r.random_range(0.0..step) };
            if d > a { d } else { a + 0.5 * step }
        };
        let inc = |r: &mut rand_chacha::ChaCha8Rng| {
            if r.random_bool(0.2) { 0.0 } else { r.random_range(0.0..step) }
        };
        s += &format!("\n[Output{}]\nName='out{}'\nRange=[{lo} {hi}]\nNumMFs={nt}\n", o + 1, o + 1);
        let mut terms: Vec<[f64; 4]> = Vec::new();
        for k in 0..nt {
            let t = if k == 0 {
                let a = lo - r.random_range(0.0..0.5 * step);
                let b = a + inc(r);
                let c = b + inc(r);
                [a, b, c, end(r, a, c)]
            } else {
                let prev = terms[k - 1];
                let floor = if k >= 2 { prev[1].max(terms[k - 2][3]) } else { prev[1] };
                // Start inside the previous term's falling edge, or just past it (a gap).
                let a = r.random_range(floor..prev[3] + 0.2 * step).max(floor);
                let b = a + inc(r);
                let c = b.max(prev[3]) + inc(r);
                [a, b, c, end(r, a, c)]
            };
            terms.push(t);
        }
        for (k, t) in terms.iter().enumerate() {
            let kind = if t[1] == t[2] {
                format!("'trimf',[{} {} {}]", t[0], t[1], t[3])
            } else {
                format!("'trapmf',[{} {} {} {}]", t[0], t[1], t[2], t[3])
            };
            s += &format!("MF{}='o{}':{kind}\n", k + 1, k + 1);
        }
    }
    s += "\n[Rules]\n";
    for _ in 0..nr {
        let mut ante: Vec<usize> = terms_in.iter().map(|&nt| r.random_range(0..=nt)).collect();
        if ante.iter().all(|&a| a == 0) {
            ante[0] = 1;
        }
        let mut cons: Vec<usize> = terms_out.iter().map(|&nt| r.random_range(0..=nt)).collect();
        if cons.iter().all(|&c| c == 0) {
            cons[0] = 1;
        }
        let join = |v: &[usize]| v.iter().map(|a| a.to_string()).collect::<Vec<_>>().join(" ");
        let w = if r.random_bool(0.7) { 1.0 } else { r.random_range(0.0..1.0) };
        s += &format!("{}, {} ({w}) : 1\n", join(&ante), join(&cons));
    }
    s
}

/// A random min–max–centroid system whose output terms are drawn independently on a coarse
/// grid (so that equal corners, vertical edges, shared supports and nesting are common),
/// in any order; most qualify for the kernel, many do not.
fn random_grid_fis_text(r: &mut rand_chacha::ChaCha8Rng) -> String {
    let mut text = random_kernel_fis_text(r);
    let at = text.find("\n[Output1]").unwrap();
    let rules = text.find("\n[Rules]").unwrap();
    let outputs = text[at..rules].matches("[Output").count();
    let mut block = String::new();
    for o in 0..outputs {
        let nt: usize = text[at..rules]
            .split(&format!("[Output{}]", o + 1))
            .nth(1)
            .and_then(|s| s.split("NumMFs=").nth(1))
            .and_then(|s| s.lines().next())
            .unwrap()
            .parse()
            .unwrap();
        block += &format!("\n[Output{}]\nName='out{}'\nRange=[0 4]\nNumMFs={nt}\n", o + 1, o + 1);
        for t in 0..nt {
            let mut p: Vec<f64> = (0..4).map(|_| f64::from(r.random_range(-2..=10i32)) * 0.5).collect();
            p.sort_by(f64::total_cmp);
            if p[0] == p[3] {
                p[3] += 0.5;
            }
            let shape = if p[1] == p[2] {
                format!("'trimf',[{} {} {}]", p[0], p[1], p[3])
            } else {
                format!("'trapmf',[{} {} {} {}]", p[0], p[1], p[2], p[3])
            };
            block += &format!("MF{}='g{}':{shape}\n", t + 1, t + 1);
        }
    }
    text.replace_range(at..rules, &block);
    text
}

/// The closed-form kernel (what `evaluate` runs for a system that qualifies) against the
/// general path and the plain reference, on random systems built to qualify and on the
/// shipped ones: the same outputs to 10⁻¹² of the range, the same defaults.
#[test]
fn the_kernel_is_the_general_and_the_reference_evaluation() {
    let mut r = rng(21);
    let mut systems: Vec<(String, Fis)> = SHIPPED.iter().map(|n| (n.to_string(), shipped(n))).collect();
    for k in 0..400 {
        let text = random_kernel_fis_text(&mut r);
        let fis = Fis::from_fis_str(&text, "random").unwrap();
        assert!(fis.has_kernel(), "random system #{k} was built to qualify:\n{text}");
        systems.push((format!("random #{k}"), fis));
    }
    // And systems drawn without regard to the conditions: output terms anywhere on a coarse
    // grid, in any order (nested, identical, right-to-left, cut by the range), kept when
    // the kernel takes them — so a condition too loose would show here.
    let mut drawn = 0;
    while drawn < 400 {
        let text = random_grid_fis_text(&mut r);
        let fis = Fis::from_fis_str(&text, "grid").unwrap();
        if fis.has_kernel() {
            systems.push((format!("random grid #{drawn}"), fis));
            drawn += 1;
        }
    }
    let (mut compared, mut defaulted) = (0, 0);
    for (name, fis) in &systems {
        assert!(fis.has_kernel(), "{name}");
        let n = fis.num_outputs();
        for _ in 0..if name.starts_with("random") { 100 } else { 20_000 } {
            let x = random_inputs(fis, &mut r);
            let (mut fast, mut general, mut slow) = (vec![f64::NAN; n], vec![f64::NAN; n], vec![f64::NAN; n]);
            let a = fis.evaluate(&x, &mut fast).unwrap();
            let b = fis.evaluate_general(&x, &mut general).unwrap();
            let c = fis.evaluate_reference(&x, &mut slow).unwrap();
            assert_eq!(a, b, "{name} at {x:?}: one defaulted, the other not");
            assert_eq!(a, c, "{name} at {x:?}: one defaulted, the other not");
            defaulted += a.any_defaulted() as usize;
            for o in 0..n {
                let (lo, hi) = fis.outputs[o].range;
                let close = |u: f64, v: f64| (u - v).abs() <= 1e-12 * (hi - lo);
                assert!(
                    close(fast[o], general[o]) && close(fast[o], slow[o]),
                    "{name} output {o} at {x:?}: kernel {}, general {}, reference {}\n{}",
                    fast[o],
                    general[o],
                    slow[o],
                    fis.to_fis_string()
                );
            }
            compared += 1;
        }
    }
    assert!(compared > 180_000 && defaulted > 100, "{compared} rows, {defaulted} defaulted");
}

/// What the kernel cannot take goes the general way: each change below breaks one of its
/// conditions on a system that qualifies.
#[test]
fn the_kernel_refuses_what_it_cannot_integrate() {
    let base = shipped_text("force.fis");
    assert!(Fis::from_fis_str(&base, "force").unwrap().has_kernel());
    use omnifuzz_controller::fuzzy::NoKernel;
    let changed = [
        ("AndMethod='min'", "AndMethod='prod'", NoKernel::Methods),
        ("ImpMethod='min'", "ImpMethod='prod'", NoKernel::Methods),
        ("AggMethod='max'", "AggMethod='sum'", NoKernel::Methods),
        ("DefuzzMethod='centroid'", "DefuzzMethod='bisector'", NoKernel::Methods),
        // A NOT clause, an OR rule, a NOT conclusion.
        ("1 2, 1 (1) : 1", "-1 2, 1 (1) : 1", NoKernel::NotPlainAnd),
        ("1 2, 1 (1) : 1", "1 2, 1 (1) : 2", NoKernel::NotPlainAnd),
        ("1 2, 1 (1) : 1", "1 2, -1 (1) : 1", NoKernel::NotPlainAnd),
        // A smooth input term; a smooth output term.
        ("MF1='N':'trapmf',[-10 -10 0 2]", "MF1='N':'gaussmf',[2 0]", NoKernel::SmoothTerm),
        ("MF1='Z':'trimf',[-4 0 4]", "MF1='Z':'gaussmf',[2 0]", NoKernel::SmoothTerm),
        // Three output terms over one point; one output term inside another.
        ("MF3='SL':'trimf',[4 8 12]", "MF3='SL':'trimf',[3 8 12]", NoKernel::ThreeOverlap),
        ("MF2='VSL':'trimf',[0 4 8]", "MF2='VSL':'trimf',[-3 -2 -1]", NoKernel::NotEdgeOnEdge),
    ];
    for (from, to, why) in changed {
        assert_eq!(base.matches(from).count(), 1, "{from}");
        let fis = Fis::from_fis_str(&base.replace(from, to), "changed").unwrap();
        assert_eq!(fis.no_kernel(), Some(why), "{from} → {to}");
        assert!(!fis.has_kernel());
    }
    // More rules than one 64-bit word holds.
    let mut text = base.replace("NumRules=8", "NumRules=65");
    for _ in 0..57 {
        text += "1 2, 1 (1) : 1\n";
    }
    assert_eq!(Fis::from_fis_str(&text, "many").unwrap().no_kernel(), Some(NoKernel::TooManyRules));
    // More input terms than its degree table holds: three inputs of eleven terms.
    let mut spec = shipped("angle.fis").spec().clone();
    for v in spec.inputs.iter_mut() {
        let first = v.terms[0].clone();
        while v.terms.len() < 11 {
            v.terms.push(first.clone()).unwrap();
        }
    }
    assert_eq!(Fis::compile(spec).unwrap().no_kernel(), Some(NoKernel::TooManyInputTerms));
}

/// A NaN or infinite input, in any position, is refused with its index before any output
/// is written — by the kernel as by the general path.
#[test]
fn a_non_finite_input_is_refused_before_anything_is_written() {
    use omnifuzz_controller::fuzzy::EvalError;
    for name in SHIPPED {
        let fis = shipped(name);
        let mut sum = shipped(name).spec().clone();
        sum.aggregation = omnifuzz_controller::fuzzy::Aggregation::Sum;
        let general = Fis::compile(sum).unwrap();
        assert!(fis.has_kernel() && !general.has_kernel(), "{name}");
        for system in [&fis, &general] {
            for i in 0..system.num_inputs() {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut x = vec![0.5; system.num_inputs()];
                    x[i] = bad;
                    let mut y = [42.0];
                    match system.evaluate(&x, &mut y) {
                        Err(EvalError::NotFinite { index, value, .. }) => {
                            assert!(index == i && value.to_bits() == bad.to_bits(), "{name}: {index} {value}")
                        }
                        other => panic!("{name} input {i} = {bad}: {other:?}"),
                    }
                    assert_eq!(y, [42.0], "{name}: an output was written");
                }
            }
        }
    }
}

/// A system moved far from 0 answers as it did, moved: the kernel integrates about the
/// output range's midpoint, so its centroid is as precise at 1000 (or 10⁶) as at 0.
#[test]
fn a_system_far_from_zero_is_as_precise_as_near_it() {
    let system = |shift: f64| {
        let text = format!(
            "[System]\nName='far'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules=2\n\
             AndMethod='min'\nOrMethod='max'\nImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n\n\
             [Input1]\nName='x'\nRange=[0 1]\nNumMFs=2\nMF1='lo':'trimf',[0 0 1]\nMF2='hi':'trimf',[0 1 1]\n\n\
             [Output1]\nName='y'\nRange=[{} {}]\nNumMFs=2\nMF1='A':'trimf',[{} {} {}]\nMF2='B':'trimf',[{} {} {}]\n\n\
             [Rules]\n1, 1 (1) : 1\n2, 2 (1) : 1\n",
            shift,
            shift + 1.0,
            shift,
            shift + 0.25,
            shift + 0.5,
            shift + 0.5,
            shift + 0.75,
            shift + 1.0
        );
        Fis::from_fis_str(&text, "far").unwrap()
    };
    let near = system(0.0);
    assert!(near.has_kernel());
    for shift in [1000.0, 1e6] {
        let far = system(shift);
        assert!(far.has_kernel());
        for k in 0..=100 {
            let x = [k as f64 / 100.0];
            let (a, b) = (eval1(&near, &x), eval1(&far, &x) - shift);
            // Within 10⁻¹² of the range, or of the output's own rounding at `shift`.
            let tolerance = 1e-12f64.max(2.0 * f64::EPSILON * shift);
            assert!((a - b).abs() <= tolerance, "shifted by {shift} at {x:?}: {a} vs {b}");
        }
    }
}

/// Narrow terms far from 0: two triangles 2·10⁻⁶ wide at either end of [1000, 1001], clipped
/// at 0.55 and 0.45. Corners rounded at 1000's precision would put the centroid off by
/// ~10⁻⁸ of the range; the kernel's is within 10⁻¹² of the exact one.
#[test]
fn narrow_terms_far_from_zero_keep_their_precision() {
    let text = "[System]\nName='narrow'\nType='mamdani'\nNumInputs=1\nNumOutputs=1\nNumRules=2\n\
        AndMethod='min'\nOrMethod='max'\nImpMethod='min'\nAggMethod='max'\nDefuzzMethod='centroid'\n\n\
        [Input1]\nName='x'\nRange=[0 1]\nNumMFs=2\nMF1='lo':'trimf',[0 0 1]\nMF2='hi':'trimf',[0 1 1]\n\n\
        [Output1]\nName='y'\nRange=[1000 1001]\nNumMFs=2\n\
        MF1='A':'trimf',[1000 1000.000001 1000.000002]\nMF2='B':'trimf',[1000.999998 1000.999999 1001]\n\n\
        [Rules]\n1, 1 (1) : 1\n2, 2 (1) : 1\n";
    let fis = Fis::from_fis_str(text, "narrow").unwrap();
    assert!(fis.has_kernel());
    // Each clipped triangle is symmetric about its apex, with area h·w·(2 − w), h its half-width.
    let (wa, wb) = (0.55, 0.45);
    let (ma, mb) = (wa * (2.0 - wa), wb * (2.0 - wb));
    let exact = 1000.0 + (ma * 1e-6 + mb * 0.999999) / (ma + mb);
    let y = eval1(&fis, &[0.45]);
    assert!((y - exact).abs() <= 1e-12, "{y} vs {exact}: off by {:e}", y - exact);
}
