//! Issue 17's acceptance "better than a naive fit, by a factor of two": on each of the
//! three virtual truths and two noise seeds, every identification tool against the
//! plain baseline of `tests/baselines/` on the same recording of the daemon. Per
//! parameter (worst over the directions, valves or pumps) the rule is
//!
//! ```text
//! tool ≤ ½·baseline,   or   baseline ≤ ¼·tolerance and tool ≤ tolerance
//! ```
//!
//! with the tolerances of `identify_truths.rs`. The table of both is printed and
//! written to `$CARGO_TARGET_TMPDIR/fits_vs_baselines.md`.
//!
//! On truth C the flow meter reads with a gain error that neither fit can separate
//! (the tools warn about it: `mismatch_truth.rs`). There k_v, D and k_leak are compared
//! with the truth as that meter sees it (× its gain), so that the rule compares the two
//! estimators, not the meter.
//!
//! Rows where the rule does not hold yet are listed in [`KNOWN_MISSES`] (open in issue
//! 17): the test fails on any other miss, and says so when a known miss holds.

use end_to_end::{record_virtual, ufsc, workspace_root as root};
use identify::input::Dataset;
use identify::Report as _;
use model::rig::{PumpLeakage, Valve};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

#[path = "shared/crossings.rs"]
mod crossings;
#[path = "baselines/flow.rs"]
mod flow_baseline;
#[path = "baselines/friction.rs"]
mod friction_baseline;
#[path = "baselines/leakage.rs"]
mod leakage_baseline;
#[path = "baselines/timing.rs"]
mod timing_baseline;

const TRUTHS: [(&str, &str); 3] = [
    ("A", "rigs/virtual/ufsc-deha.toml"),
    ("B", "rigs/virtual/rebuilt-deha.toml"),
    ("C", "rigs/virtual/mismatch-deha.toml"),
];
const SEEDS: [u64; 2] = [1, 2];
const EXPERIMENTS: [&str; 4] = [
    "experiments/friction-map.toml",
    "experiments/flow-coefficient.toml",
    "experiments/pump-leakage.toml",
    "experiments/valve-timing.toml",
];

/// (truth, seed, parameter) where the rule does not hold yet: none (measured
/// 2026-12-23). Kept, so that a change that breaks a row can be seen and named here
/// while it is worked on; the test fails on any other miss and on a listed row that
/// holds.
const KNOWN_MISSES: &[(&str, u64, &str)] = &[];

/// One row of the table.
struct Row {
    truth: &'static str,
    seed: u64,
    param: String,
    tool: f64,
    baseline: f64,
    tolerance: f64,
    unit: &'static str,
}

impl Row {
    fn holds(&self) -> bool {
        self.tool <= 0.5 * self.baseline || (self.baseline <= 0.25 * self.tolerance && self.tool <= self.tolerance)
    }
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

/// The rows of one truth and seed.
fn rows(truth: &'static str, virtual_rig: &str, seed: u64, dir: &Path) -> Vec<Row> {
    let vr = config::virtual_rig::load(&root().join(virtual_rig)).unwrap();
    let t = &vr.truth.rig;
    let meter = vr.sensor("q_m").map_or(1.0, |s| s.gain);
    let files: Vec<PathBuf> = EXPERIMENTS.iter().map(|e| record_virtual(virtual_rig, truth, e, seed, dir)).collect();
    let open = |p: &Path| Dataset::open(p, Some(&ufsc())).unwrap();
    let mut out = Vec::new();
    let mut push = |param: &str, tool: f64, baseline: f64, tolerance: f64, unit| {
        out.push(Row { truth, seed, param: param.to_string(), tool, baseline, tolerance, unit })
    };
    let rel = |got: f64, want: f64| ((got - want) / want).abs();

    // Friction: F_S, F_C, v_s, σ2 per direction.
    let ds = open(&files[0]);
    let r = identify::friction::identify(&ds, &Default::default()).unwrap();
    let base = friction_baseline::fit(&ds);
    let fits = [r.positive.as_ref().expect("positive fit"), r.negative.as_ref().expect("negative fit")];
    let sets = [t.friction.positive, t.friction.negative];
    for (k, (name, tol)) in [("F_S", 0.03), ("F_C", 0.03), ("v_s", 0.10), ("sigma2", 0.05)].into_iter().enumerate() {
        let (mut tool, mut bl) = (0.0f64, 0.0f64);
        for d in 0..2 {
            let s = sets[d];
            let want = [s.f_s, s.f_c, s.v_s, s.sigma2][k];
            tool = tool.max(rel([fits[d].f_s, fits[d].f_c, fits[d].v_s, fits[d].sigma2][k], want));
            bl = bl.max(rel([base[d].0, base[d].1, base[d].2, base[d].3][k], want));
        }
        push(&format!("friction {name}"), tool, bl, tol, "%");
    }

    // Flow coefficients: k_v of every valve both ways.
    let ds = open(&files[1]);
    let j = identify::flow::identify(&ds).unwrap().to_json();
    let base = flow_baseline::fit(&ds);
    let (mut tool, mut bl) = (0.0f64, 0.0f64);
    for v in Valve::ALL {
        for (forward, key, dir) in [(true, "k_v_12", "12"), (false, "k_v_21", "21")] {
            let want = meter * t.valve(v).k_v(forward, t.fluid.density);
            tool = tool.max(rel(num(&j["valves"][v.name()][key], key), want));
            let b = base.get(&(v.name().to_string(), dir.to_string())).copied().unwrap_or(f64::NAN);
            bl = bl.max(if b.is_finite() { rel(b, want) } else { f64::INFINITY });
        }
    }
    push("flow k_v", tool, bl, 0.02, "%");

    // Pump displacement and leakage.
    let ds = open(&files[2]);
    let j = identify::leakage::identify(&ds).unwrap().to_json();
    let base = leakage_baseline::fit(&ds);
    let (mut d_tool, mut d_bl, mut k_tool, mut k_bl) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for (i, pump) in t.pump.pumps.iter().enumerate() {
        let p = &j["pumps"][(i + 1).to_string()];
        let PumpLeakage::Laminar(k) = pump.leakage else { panic!("truth {truth}: the leakage is laminar") };
        let (d_want, k_want) = (meter * pump.displacement, meter * k);
        let (bd, bk) = base.get(&(i as u32 + 1)).copied().unwrap_or((f64::NAN, f64::NAN));
        d_tool = d_tool.max(rel(num(&p["D"], "D"), d_want));
        k_tool = k_tool.max(rel(num(&p["k_leak"], "k_leak"), k_want));
        d_bl = d_bl.max(rel(bd, d_want));
        k_bl = k_bl.max(rel(bk, k_want));
    }
    push("pump D", d_tool, d_bl, 0.01, "%");
    push("pump k_leak", k_tool, k_bl, 0.05, "%");

    // Valve timing: against the noise-free crossings of the truth's own bench.
    let config::experiment::ExperimentKind::ValveTiming(exp) =
        config::experiment::load(&root().join(EXPERIMENTS[3])).unwrap().kind
    else {
        panic!("a valve-timing experiment");
    };
    let tau = vr.sensor("p_v1").expect("p_v1 transmitter").response_time;
    let ds = open(&files[3]);
    let j = identify::timing::identify(&ds).unwrap().to_json();
    let base = timing_baseline::fit(&ds);
    let mut worst = [(0.0f64, 0.0f64); 4];
    for &v in &exp.valves {
        let want = crossings::true_crossings(t, &vr.imperfections, tau, &exp, v);
        let b = base.get(v.name()).copied().unwrap_or([f64::NAN; 4]);
        for (k, name) in identify::timing::TIMINGS.iter().enumerate() {
            let got = num(&j["valves"][v.name()][name]["corrected"], name);
            worst[k].0 = worst[k].0.max((got - want[k]).abs());
            worst[k].1 = worst[k].1.max(if b[k].is_finite() { (b[k] - want[k]).abs() } else { f64::INFINITY });
        }
    }
    for (k, name) in identify::timing::TIMINGS.iter().enumerate() {
        push(&format!("timing {name}"), worst[k].0, worst[k].1, 0.5e-3, "ms");
    }
    for f in files {
        let _ = std::fs::remove_file(f);
    }
    out
}

#[test]
fn every_tool_beats_the_plain_baseline_by_a_factor_of_two_on_three_truths_and_two_seeds() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fits_vs_baselines");
    std::fs::create_dir_all(&dir).unwrap();
    let dir = dir.as_path();
    // Two at a time: the machine the suite runs on has two cores.
    let jobs: Vec<(&'static str, &'static str, u64)> =
        TRUTHS.iter().flat_map(|&(n, v)| SEEDS.map(|s| (n, v, s))).collect();
    let mut all: Vec<Row> = Vec::new();
    for pair in jobs.chunks(2) {
        let got: Vec<Vec<Row>> = std::thread::scope(|s| {
            let hs: Vec<_> = pair.iter().map(|&(n, v, seed)| s.spawn(move || rows(n, v, seed, dir))).collect();
            hs.into_iter().map(|h| h.join().unwrap()).collect()
        });
        all.extend(got.into_iter().flatten());
    }
    let mut table = String::from(
        "| truth | seed | parameter | tool | baseline | tolerance | rule |\n|---|---|---|---|---|---|---|\n",
    );
    let (mut misses, mut now_hold) = (Vec::new(), Vec::new());
    for r in &all {
        let scale = if r.unit == "ms" { 1e3 } else { 100.0 };
        let known = KNOWN_MISSES.iter().any(|&(t, s, p)| t == r.truth && s == r.seed && p == r.param);
        writeln!(
            table,
            "| {} | {} | {} | {:.3} {u} | {:.3} {u} | {:.3} {u} | {} |",
            r.truth,
            r.seed,
            r.param,
            r.tool * scale,
            r.baseline * scale,
            r.tolerance * scale,
            if r.holds() {
                "holds"
            } else if known {
                "MISS (known)"
            } else {
                "MISS"
            },
            u = r.unit
        )
        .unwrap();
        match (r.holds(), known) {
            (false, false) => misses.push(format!("truth {} seed {} {}", r.truth, r.seed, r.param)),
            (true, true) => now_hold.push(format!("truth {} seed {} {}", r.truth, r.seed, r.param)),
            _ => {}
        }
    }
    eprintln!("{table}");
    std::fs::write(Path::new(env!("CARGO_TARGET_TMPDIR")).join("fits_vs_baselines.md"), &table).unwrap();
    assert!(misses.is_empty(), "the rule does not hold: {misses:?}");
    assert!(now_hold.is_empty(), "known misses that now hold (remove them from KNOWN_MISSES): {now_hold:?}");
}
