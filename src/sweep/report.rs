//! What a sweep reports: one [`Record`] per run (a row of `sweep.csv`), and per controller
//! and group of cases — all, conflicts, controls, each family, motion and drop rate — the
//! success rate with its 95 % Wilson interval, the collisions, the 5th percentile and
//! median of the minimum clearance and the time to goal ([`aggregate`], `sweep.json`);
//! plus, for each pair of controllers, how their times compare on the runs both reached.
//!
//! Percentiles interpolate linearly between order statistics (numpy's default).
//!
//! ```
//! use omnifuzz::sweep::report::{percentile, wilson};
//! assert_eq!(percentile(&[1.0, 2.0, 3.0, 4.0, 5.0], 50.0), 3.0);
//! let (lo, hi) = wilson(995, 1000);
//! assert!(lo > 0.988 && hi < 0.998, "{lo} {hi}");
//! ```

use std::fmt::Write as _;

use serde::Serialize;

use super::controllers::ControllerSpec;
use super::families::{Case, TIGHT_ROOM_M};
use omnifuzz_launcher::summary::Summary;

/// One run: a case with a controller.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Record {
    /// The case's index in the sweep.
    pub case: usize,
    /// Its scenario's name.
    pub scenario: String,
    /// Its family (`file` for a scenario file).
    pub family: String,
    /// The obstacle's motion.
    pub motion: String,
    /// The camera's drop rate.
    pub drop_rate: f64,
    /// Edge distance by which the straight-line robot misses the obstacle (< 0: hits), m.
    pub straight_miss_m: f64,
    /// Length of the straight line, m.
    pub straight_length_m: f64,
    /// Whether any robot can reach the target ([`super::families::feasible`]).
    pub feasible: bool,
    /// The room a robot at the target keeps from a parked obstacle, m (infinite: the
    /// obstacle moves; [`super::families::target_room_m`]).
    pub target_room_m: f64,
    /// The controller's name.
    pub controller: String,
    /// `estimate` or `truth`.
    pub obstacle_source: String,
    /// `reached`, `collision`, `timeout` or `diverged`.
    pub outcome: String,
    /// Simulated time to the target, if reached, s.
    pub time_to_goal_s: Option<f64>,
    /// Simulated time of the run, s.
    pub duration_s: f64,
    /// Smallest edge distance to the obstacle, m.
    pub min_clearance_m: f64,
    /// Length of the path driven, m.
    pub path_length_m: f64,
    /// EKF position RMSE while the track was current, m.
    pub ekf_rmse_m: f64,
    /// Cycles with a lost track.
    pub lost_cycles: u64,
    /// Cycles with a saturated command.
    pub saturated_cycles: u64,
    /// Cycles simulated.
    pub cycles: u64,
}

impl Record {
    /// The record of case `index` run with `spec`, summarized as `summary`.
    pub fn new(
        index: usize,
        case: &Case,
        spec: &ControllerSpec,
        summary: &Summary,
        diverged: bool,
    ) -> Record {
        let l = &case.label;
        Record {
            case: index,
            scenario: case.scenario.name.clone(),
            family: l.family.map_or("file", |f| f.name()).to_string(),
            motion: l.motion.to_string(),
            drop_rate: l.drop_rate,
            straight_miss_m: l.straight_miss_m,
            straight_length_m: l.straight_length_m,
            feasible: l.feasible,
            target_room_m: l.target_room_m,
            controller: spec.name.clone(),
            obstacle_source: super::source_name(spec.obstacle).to_string(),
            outcome: if diverged { "diverged" } else { summary.outcome.name() }.to_string(),
            time_to_goal_s: summary.time_to_goal_s,
            duration_s: summary.duration_s,
            min_clearance_m: summary.min_clearance_m,
            path_length_m: summary.path_length_m,
            ekf_rmse_m: summary.ekf_rmse_m,
            lost_cycles: summary.lost_cycles,
            saturated_cycles: summary.saturated_cycles,
            cycles: summary.cycles,
        }
    }

    /// Whether the robot reached the target.
    pub fn reached(&self) -> bool {
        self.outcome == "reached"
    }

    /// The record as one line of tab-separated fields that [`Record::from_exact_line`]
    /// reads back equal: numbers in Rust's shortest round-trip form (`NaN`, `inf`
    /// included), text with its tabs, line breaks and backslashes escaped. A shard's
    /// records travel so, and the merged sweep is the unsharded one to the bit.
    pub fn to_exact_line(&self) -> String {
        let text =
            |s: &str| s.replace('\\', "\\\\").replace('\t', "\\t").replace('\n', "\\n").replace('\r', "\\r");
        let time = self.time_to_goal_s.map_or(String::new(), |t| t.to_string());
        [
            self.case.to_string(),
            text(&self.scenario),
            text(&self.family),
            text(&self.motion),
            self.drop_rate.to_string(),
            self.straight_miss_m.to_string(),
            self.straight_length_m.to_string(),
            self.feasible.to_string(),
            self.target_room_m.to_string(),
            text(&self.controller),
            text(&self.obstacle_source),
            text(&self.outcome),
            time,
            self.duration_s.to_string(),
            self.min_clearance_m.to_string(),
            self.path_length_m.to_string(),
            self.ekf_rmse_m.to_string(),
            self.lost_cycles.to_string(),
            self.saturated_cycles.to_string(),
            self.cycles.to_string(),
        ]
        .join("\t")
    }

    /// Reads what [`Record::to_exact_line`] wrote.
    pub fn from_exact_line(line: &str) -> anyhow::Result<Record> {
        use anyhow::Context as _;
        let cells: Vec<&str> = line.split('\t').collect();
        anyhow::ensure!(cells.len() == 20, "{} fields, not the 20 of a record", cells.len());
        let text = |s: &str| -> anyhow::Result<String> {
            let mut out = String::with_capacity(s.len());
            let mut chars = s.chars();
            while let Some(c) = chars.next() {
                if c != '\\' {
                    out.push(c);
                    continue;
                }
                out.push(match chars.next() {
                    Some('\\') => '\\',
                    Some('t') => '\t',
                    Some('n') => '\n',
                    Some('r') => '\r',
                    other => anyhow::bail!("a bad escape \\{}", other.map(String::from).unwrap_or_default()),
                });
            }
            Ok(out)
        };
        let f = |k: usize| -> anyhow::Result<f64> {
            cells[k].parse().with_context(|| format!("field {}: {:?} is not a number", k + 1, cells[k]))
        };
        let u = |k: usize| -> anyhow::Result<u64> {
            cells[k].parse().with_context(|| format!("field {}: {:?} is not a count", k + 1, cells[k]))
        };
        Ok(Record {
            case: usize::try_from(u(0)?)?,
            scenario: text(cells[1])?,
            family: text(cells[2])?,
            motion: text(cells[3])?,
            drop_rate: f(4)?,
            straight_miss_m: f(5)?,
            straight_length_m: f(6)?,
            feasible: cells[7]
                .parse()
                .with_context(|| format!("field 8: {:?} is not true or false", cells[7]))?,
            target_room_m: f(8)?,
            controller: text(cells[9])?,
            obstacle_source: text(cells[10])?,
            outcome: text(cells[11])?,
            time_to_goal_s: if cells[12].is_empty() { None } else { Some(f(12)?) },
            duration_s: f(13)?,
            min_clearance_m: f(14)?,
            path_length_m: f(15)?,
            ekf_rmse_m: f(16)?,
            lost_cycles: u(17)?,
            saturated_cycles: u(18)?,
            cycles: u(19)?,
        })
    }
}

/// The header of `sweep.csv`.
pub const CSV_HEADER: &str = "case,scenario,family,motion,drop_rate,straight_miss_m,straight_length_m,\
controller,obstacle_source,outcome,time_to_goal_s,duration_s,min_clearance_m,path_length_m,path_ratio,\
ekf_rmse_m,lost_cycles,saturated_cycles,cycles,feasible,target_room_m";

/// A text cell, quoted if it holds a comma, a quote or a line break (RFC 4180).
fn cell(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s.to_string() }
}

fn number(x: f64) -> String {
    if x.is_finite() { format!("{x:.6}") } else { String::new() }
}

/// `sweep.csv`: a header and a row per record (empty cells for what a run lacks: a time
/// to goal not reached, an RMSE without a track).
pub fn csv(records: &[Record]) -> String {
    let mut s = String::with_capacity(200 * (records.len() + 1));
    s += CSV_HEADER;
    s += "\n";
    for r in records {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.case,
            cell(&r.scenario),
            r.family,
            r.motion,
            r.drop_rate,
            number(r.straight_miss_m),
            number(r.straight_length_m),
            cell(&r.controller),
            r.obstacle_source,
            r.outcome,
            r.time_to_goal_s.map(number).unwrap_or_default(),
            number(r.duration_s),
            number(r.min_clearance_m),
            number(r.path_length_m),
            number(r.path_length_m / r.straight_length_m),
            number(r.ekf_rmse_m),
            r.lost_cycles,
            r.saturated_cycles,
            r.cycles,
            r.feasible,
            number(r.target_room_m)
        );
    }
    s
}

/// The `p`-th percentile (0–100) of `sorted` (ascending), interpolated; NaN if empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => f64::NAN,
        1 => sorted[0],
        n => {
            let rank = p.clamp(0.0, 100.0) / 100.0 * (n - 1) as f64;
            let (lo, frac) = (rank.floor() as usize, rank - rank.floor());
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + frac * (sorted[hi] - sorted[lo])
        }
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials (good near 0 and 1,
/// where the normal approximation is not); (NaN, NaN) for no trials.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    // At 0 and n the bounds are exactly 0 and 1; rounding must not pull them inside.
    let lo = if k == 0 { 0.0 } else { (centre - half).max(0.0) };
    let hi = if k as f64 == n { 1.0 } else { (centre + half).min(1.0) };
    (lo, hi)
}

fn sorted(v: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = v.filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// One controller on one group of cases.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GroupStats {
    /// The controller.
    pub controller: String,
    /// The group: `all`, `conflicts`, `controls`, `files`, `family:<name>`,
    /// `motion:<name>`, `drop_rate:<rate>` — of the cases a robot can reach keeping
    /// [`TIGHT_ROOM_M`] — then `tight`, the cases it reaches only by coming closer, and
    /// `unreachable`, those it cannot (a parked obstacle on the target: there the
    /// collisions count, not the rate).
    pub group: String,
    /// Runs in the group.
    pub runs: usize,
    /// Runs that reached the target.
    pub reached: usize,
    /// reached / runs.
    pub success_rate: f64,
    /// Its 95 % Wilson interval.
    pub success_ci95: (f64, f64),
    /// Runs that ended in a collision.
    pub collisions: usize,
    /// Runs that timed out.
    pub timeouts: usize,
    /// Runs whose plant diverged.
    pub diverged: usize,
    /// 5th percentile of the minimum clearance, m.
    pub clearance_p5_m: f64,
    /// Median minimum clearance, m.
    pub clearance_median_m: f64,
    /// Median time to goal of the runs that reached, s.
    pub time_to_goal_median_s: f64,
    /// 95th percentile of the same, s.
    pub time_to_goal_p95_s: f64,
    /// Median of path length / straight-line length, runs that reached.
    pub path_ratio_median: f64,
}

/// Two controllers' times on the runs of a group that both reached.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// The controller compared.
    pub controller: String,
    /// The one it is compared with.
    pub baseline: String,
    /// The group of cases.
    pub group: String,
    /// Cases both reached.
    pub both_reached: usize,
    /// Median time to goal of `controller` on them, s.
    pub time_median_s: f64,
    /// The same of `baseline`, s.
    pub baseline_time_median_s: f64,
    /// `time_median_s / baseline_time_median_s`.
    pub median_time_ratio: f64,
    /// Cases `controller` reached and `baseline` did not.
    pub only_controller: usize,
    /// Cases `baseline` reached and `controller` did not.
    pub only_baseline: usize,
}

/// Everything `sweep.json` aggregates.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Aggregates {
    /// Per controller and group.
    pub groups: Vec<GroupStats>,
    /// Per pair of controllers (each with the ones listed after it), per kind of case.
    pub comparisons: Vec<Comparison>,
}

/// The groups a record belongs to, in report order: a case no robot can reach is in
/// `unreachable` alone, one it reaches only closer than [`TIGHT_ROOM_M`] in `tight`
/// alone, so that every other rate is of cases that can be won with room.
fn groups_of(r: &Record) -> Vec<String> {
    if !r.feasible {
        return vec!["unreachable".into()];
    }
    if r.target_room_m < TIGHT_ROOM_M {
        return vec!["tight".into()];
    }
    let kind = match r.family.as_str() {
        "control" => "controls",
        "file" => "files",
        _ => "conflicts",
    };
    vec![
        "all".into(),
        kind.into(),
        format!("family:{}", r.family),
        format!("motion:{}", r.motion),
        format!("drop_rate:{}", r.drop_rate),
    ]
}

fn stats(controller: &str, group: &str, runs: &[&Record]) -> GroupStats {
    let reached = runs.iter().filter(|r| r.reached()).count();
    let count = |o: &str| runs.iter().filter(|r| r.outcome == o).count();
    let clearance = sorted(runs.iter().map(|r| r.min_clearance_m));
    let times = sorted(runs.iter().filter_map(|r| r.time_to_goal_s));
    let ratios = sorted(runs.iter().filter(|r| r.reached()).map(|r| r.path_length_m / r.straight_length_m));
    GroupStats {
        controller: controller.to_string(),
        group: group.to_string(),
        runs: runs.len(),
        reached,
        success_rate: if runs.is_empty() { f64::NAN } else { reached as f64 / runs.len() as f64 },
        success_ci95: wilson(reached, runs.len()),
        collisions: count("collision"),
        timeouts: count("timeout"),
        diverged: count("diverged"),
        clearance_p5_m: percentile(&clearance, 5.0),
        clearance_median_m: percentile(&clearance, 50.0),
        time_to_goal_median_s: percentile(&times, 50.0),
        time_to_goal_p95_s: percentile(&times, 95.0),
        path_ratio_median: percentile(&ratios, 50.0),
    }
}

/// The aggregates of a sweep's records over its `controllers` (in their order).
pub fn aggregate(records: &[Record], controllers: &[String]) -> Aggregates {
    // Each record's groups once (a campaign has 10⁵–10⁶ records).
    let tagged: Vec<(&Record, Vec<String>)> = records.iter().map(|r| (r, groups_of(r))).collect();
    let mut names: Vec<String> = Vec::new();
    for (_, gs) in &tagged {
        for g in gs {
            if !names.contains(g) {
                names.push(g.clone());
            }
        }
    }
    // Fixed order: the summary groups first, then each kind of group sorted.
    let rank = |g: &str| {
        ["all", "conflicts", "controls", "files", "tight", "unreachable"]
            .iter()
            .position(|x| *x == g)
            .unwrap_or(6)
    };
    names.sort_by(|a, b| rank(a).cmp(&rank(b)).then_with(|| a.cmp(b)));
    let mut groups = Vec::new();
    for c in controllers {
        for g in &names {
            let runs: Vec<&Record> = tagged
                .iter()
                .filter(|(r, gs)| &r.controller == c && gs.contains(g))
                .map(|(r, _)| *r)
                .collect();
            if !runs.is_empty() {
                groups.push(stats(c, g, &runs));
            }
        }
    }
    let mut comparisons = Vec::new();
    for (i, c) in controllers.iter().enumerate() {
        for b in &controllers[i + 1..] {
            for g in ["conflicts", "controls", "files"] {
                if let Some(x) = compare(&tagged, c, b, g) {
                    comparisons.push(x);
                }
            }
        }
    }
    Aggregates { groups, comparisons }
}

fn compare(
    records: &[(&Record, Vec<String>)],
    controller: &str,
    baseline: &str,
    group: &str,
) -> Option<Comparison> {
    let of = |name: &str| -> Vec<&Record> {
        records
            .iter()
            .filter(|(r, gs)| r.controller == name && gs.iter().any(|g| g == group))
            .map(|(r, _)| *r)
            .collect()
    };
    let (mine, theirs) = (of(controller), of(baseline));
    if mine.is_empty() {
        return None;
    }
    // The baseline's run of each case (the first, were there two), found by case.
    let mut by_case: std::collections::HashMap<usize, &Record> = std::collections::HashMap::new();
    for t in &theirs {
        by_case.entry(t.case).or_insert(t);
    }
    let mut pairs = Vec::new();
    let (mut only_controller, mut only_baseline) = (0, 0);
    for m in &mine {
        let Some(t) = by_case.get(&m.case) else { continue };
        match (m.time_to_goal_s, t.time_to_goal_s) {
            (Some(a), Some(b)) => pairs.push((a, b)),
            (Some(_), None) => only_controller += 1,
            (None, Some(_)) => only_baseline += 1,
            (None, None) => {}
        }
    }
    let a = sorted(pairs.iter().map(|p| p.0));
    let b = sorted(pairs.iter().map(|p| p.1));
    let (ma, mb) = (percentile(&a, 50.0), percentile(&b, 50.0));
    Some(Comparison {
        controller: controller.to_string(),
        baseline: baseline.to_string(),
        group: group.to_string(),
        both_reached: pairs.len(),
        time_median_s: ma,
        baseline_time_median_s: mb,
        median_time_ratio: ma / mb,
        only_controller,
        only_baseline,
    })
}

fn pct(x: f64) -> String {
    if x.is_finite() { format!("{:.1}", 100.0 * x) } else { "n/a".into() }
}

fn val(x: f64, decimals: usize) -> String {
    if x.is_finite() { format!("{x:.decimals$}") } else { "n/a".into() }
}

fn row(s: &mut String, g: &GroupStats, width: usize) {
    let _ = writeln!(
        s,
        "  {:width$}  {:>5}  {:>6} {:>15}  {:>5}  {:>5}  {:>8}  {:>8}  {:>8}",
        g.controller,
        g.runs,
        pct(g.success_rate),
        format!("[{}, {}]", pct(g.success_ci95.0), pct(g.success_ci95.1)),
        g.collisions,
        g.timeouts + g.diverged,
        val(g.clearance_p5_m, 3),
        val(g.clearance_median_m, 3),
        val(g.time_to_goal_median_s, 2)
    );
}

/// The terminal table: per group (all groups but per-motion, which repeat the families),
/// each controller's figures; then the time ratios on conflicts.
pub fn text(a: &Aggregates, controllers: &[String]) -> String {
    let mut s = String::new();
    let width = controllers.iter().map(|c| c.len()).max().unwrap_or(10).max(10);
    let mut names: Vec<&str> = Vec::new();
    for g in a.groups.iter().filter(|g| !g.group.starts_with("motion:") && g.group != "all") {
        if !names.contains(&g.group.as_str()) {
            names.push(&g.group);
        }
    }
    let _ = write!(
        s,
        "  {:width$}  {:>5}  {:>6} {:>15}  {:>5}  {:>5}  {:>8}  {:>8}  {:>8}",
        "controller", "runs", "reach%", "95% CI", "coll", "tmout", "clr p5", "clr p50", "t p50 s"
    );
    for name in names {
        let _ = write!(s, "\n{name}\n");
        for g in a.groups.iter().filter(|g| g.group == name) {
            row(&mut s, g, width);
        }
    }
    let conflicts: Vec<&Comparison> = a.comparisons.iter().filter(|c| c.group != "controls").collect();
    if !conflicts.is_empty() {
        let _ = writeln!(s, "\ntime to goal on the cases both reached (median, controller / baseline)");
        for c in conflicts {
            // No case both reached: no times to set side by side (not "NaN s / NaN s").
            let times = match c.both_reached {
                0 => "no times to compare".to_string(),
                _ => format!(
                    "{:.2} s / {:.2} s = {}",
                    c.time_median_s,
                    c.baseline_time_median_s,
                    val(c.median_time_ratio, 3)
                ),
            };
            let _ = writeln!(
                s,
                "  {:width$} / {:width$}  {:>9}  {:>5} both, {times}; only one reached: {} / {}",
                c.controller, c.baseline, c.group, c.both_reached, c.only_controller, c.only_baseline
            );
        }
    }
    s
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A record for tests (the failures module's too).
    pub(crate) fn record(
        case: usize,
        controller: &str,
        family: &str,
        outcome: &str,
        t: Option<f64>,
        clearance: f64,
    ) -> Record {
        Record {
            case,
            scenario: format!("c{case}"),
            family: family.into(),
            motion: "circular".into(),
            drop_rate: 0.2,
            straight_miss_m: -0.1,
            straight_length_m: 10.0,
            feasible: true,
            target_room_m: f64::INFINITY,
            controller: controller.into(),
            obstacle_source: "estimate".into(),
            outcome: outcome.into(),
            time_to_goal_s: t,
            duration_s: t.unwrap_or(60.0),
            min_clearance_m: clearance,
            path_length_m: 11.0,
            ekf_rmse_m: 0.01,
            lost_cycles: 0,
            saturated_cycles: 0,
            cycles: 1000,
        }
    }

    #[test]
    fn a_record_travels_as_an_exact_line_and_comes_back_to_the_bit() {
        let mut r = record(7, "ablation/r\t12.toml", "escort", "timeout", None, -0.0);
        r.scenario = "a\\b\nc,d".into();
        r.ekf_rmse_m = f64::NAN;
        r.straight_miss_m = 0.1 + 0.2;
        r.path_length_m = f64::MIN_POSITIVE;
        let line = r.to_exact_line();
        assert!(!line.contains('\n'));
        let back = Record::from_exact_line(&line).unwrap();
        assert_eq!(back.to_exact_line(), line);
        assert_eq!((back.scenario.as_str(), back.controller.as_str()), ("a\\b\nc,d", "ablation/r\t12.toml"));
        let bits = |r: &Record| {
            [
                r.drop_rate,
                r.straight_miss_m,
                r.straight_length_m,
                r.target_room_m,
                r.duration_s,
                r.min_clearance_m,
            ]
            .into_iter()
            .chain([r.path_length_m, r.ekf_rmse_m])
            .map(f64::to_bits)
            .collect::<Vec<_>>()
        };
        assert_eq!(bits(&back), bits(&r));
        assert_eq!(back.time_to_goal_s, None);
        let mut reached = r.clone();
        reached.time_to_goal_s = Some(12.345678901234567);
        assert_eq!(
            Record::from_exact_line(&reached.to_exact_line()).unwrap().time_to_goal_s,
            reached.time_to_goal_s
        );
        for bad in ["", "1\t2", &line.replace("NaN", "nan?"), &line.replacen("7", "-7", 1)] {
            assert!(Record::from_exact_line(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn groups_count_outcomes_and_compare_on_shared_successes() {
        let r = vec![
            record(0, "a", "circular", "reached", Some(10.0), 0.5),
            record(0, "b", "circular", "reached", Some(20.0), 0.4),
            record(1, "a", "circular", "collision", None, -0.01),
            record(1, "b", "circular", "reached", Some(12.0), 0.3),
            record(2, "a", "control", "reached", Some(9.0), 2.0),
            record(2, "b", "control", "timeout", None, 2.0),
        ];
        let agg = aggregate(&r, &["a".into(), "b".into()]);
        let g =
            |c: &str, g: &str| agg.groups.iter().find(|x| x.controller == c && x.group == g).unwrap().clone();
        let a = g("a", "conflicts");
        assert_eq!((a.runs, a.reached, a.collisions), (2, 1, 1));
        assert_eq!(a.success_rate, 0.5);
        assert_eq!(g("b", "controls").timeouts, 1);
        assert_eq!(g("a", "all").runs, 3);
        assert_eq!(g("a", "drop_rate:0.2").runs, 3);
        let c = agg
            .comparisons
            .iter()
            .find(|c| c.controller == "a" && c.baseline == "b" && c.group == "conflicts")
            .unwrap();
        assert_eq!((c.both_reached, c.only_controller, c.only_baseline), (1, 0, 1));
        assert_eq!(c.median_time_ratio, 0.5);
        // The first groups are the summary ones.
        assert_eq!(agg.groups[0].group, "all");
        assert_eq!(agg.groups[1].group, "conflicts");
        // A case no robot can reach is counted apart, never against a rate.
        let mut walled = record(3, "a", "parked-near-target", "timeout", None, 0.02);
        walled.feasible = false;
        let with = aggregate(&[r.clone(), vec![walled]].concat(), &["a".into(), "b".into()]);
        let g = |g: &str| with.groups.iter().find(|x| x.controller == "a" && x.group == g).cloned();
        assert_eq!(g("all").unwrap().runs, 3);
        assert_eq!(g("conflicts").unwrap().runs, 2);
        assert!(g("family:parked-near-target").is_none());
        assert_eq!(g("unreachable").map(|u| (u.runs, u.timeouts, u.collisions)), Some((1, 1, 0)));
        // So is one with room for the body but less than TIGHT_ROOM_M.
        let mut tight = record(4, "a", "parked-near-target", "reached", Some(20.0), 0.1);
        tight.target_room_m = 0.1;
        let with = aggregate(&[r.clone(), vec![tight]].concat(), &["a".into()]);
        let g = |g: &str| with.groups.iter().find(|x| x.group == g).cloned();
        assert_eq!(g("tight").map(|t| (t.runs, t.reached)), Some((1, 1)));
        assert_eq!(g("all").unwrap().runs, 3);
    }

    #[test]
    fn csv_has_a_cell_per_column_and_blanks_what_a_run_lacks() {
        let text = csv(&[record(3, "a", "control", "timeout", None, 1.0)]);
        let columns = CSV_HEADER.split(',').count();
        let row = text.lines().nth(1).unwrap();
        assert_eq!(row.split(',').count(), columns);
        assert!(row.contains(",timeout,,"), "{row}");
    }

    #[test]
    fn wilson_brackets_the_rate_and_percentiles_interpolate() {
        for (k, n) in [(0, 10), (10, 10), (3, 7), (999, 1000)] {
            let (lo, hi) = wilson(k, n);
            let p = k as f64 / n as f64;
            assert!(lo <= p && p <= hi && (0.0..=1.0).contains(&lo) && hi <= 1.0, "{k}/{n}");
        }
        assert!(wilson(0, 0).0.is_nan());
        assert_eq!(percentile(&[0.0, 10.0], 5.0), 0.5);
        assert!(percentile(&[], 50.0).is_nan());
    }
}
