//! The dynamic LuGre fit (`identify friction --dynamic`, issue 17 deliverable 4) on the
//! friction map of all three virtual truths, two seeds each, as a technician runs it
//! (the documented rig, the command line, `--json`, `--write-rig`):
//!
//! - σ0 is identified in both directions of every recording (every breakaway ramp
//!   excites pre-sliding) and within 20 % of the truth;
//! - σ1 is "not identifiable" on truths A and B (σ1 = 0.1 N·s/m: far below what the
//!   presliding sweep resolves; the test checks that the truth's σ1 moves the
//!   simulated x by less than 0.1 σ_x), and identified within a factor of two on truth C
//!   (σ1 = 2000 N·s/m), whose bristles the map's presliding sweep excites (the test
//!   checks that it does: the truth's rod simulated with and without its σ1 on the
//!   recorded sweep force differs by several σ_x);
//! - the sweep's position-transducer response time is within 0.2 ms of the truths'
//!   (1 ms, which the documented rig does not give) and its moving mass within 5 %;
//! - the standard errors are honest: every identified σ0 (and F_S on A and B, whose
//!   friction does not drift) is within [`MAX_Z`] standard errors of the truth, their
//!   RMS error/SE at most [`MAX_RMS_Z`], and each small enough (10 %) to mean something;
//! - `--write-rig` writes σ0 and σ1 exactly where they are identified.
//!
//! The six recordings and fits run two at a time (the machine has two cores).

use end_to_end::{command, run_json, shared_recording, ufsc, workspace_root as root};
use identify::friction_dynamic as dy;
use identify::input::Dataset;
use serde_json::Value;
use std::path::{Path, PathBuf};

struct Truth {
    name: &'static str,
    virtual_rig: &'static str,
    /// Whether its friction is constant during the run (truth C's drifts as the oil warms).
    steady_friction: bool,
}

const TRUTHS: [Truth; 3] = [
    Truth { name: "A", virtual_rig: "rigs/virtual/ufsc-deha.toml", steady_friction: true },
    Truth { name: "B", virtual_rig: "rigs/virtual/rebuilt-deha.toml", steady_friction: true },
    Truth { name: "C", virtual_rig: "rigs/virtual/mismatch-deha.toml", steady_friction: false },
];
const SEEDS: [u64; 2] = [1, 2];
const FRICTION_MAP: &str = "experiments/friction-map.toml";
const DIRECTIONS: [&str; 2] = ["positive", "negative"];

/// Bounds on error/SE, per check and as the RMS over all checks (σ0 both ways, F_S
/// on A and B: 20). They must catch standard errors that are too small (the first
/// estimate, (JᵀJ)⁻¹·χ²_red·τ, was 60–2500× too small) without failing by chance on
/// calibrated ones. A bound of 3 per check does not: with normal errors and calibrated
/// standard errors one check in 370 exceeds it, so one run in about 20 fails somewhere.
/// Measured, over 24 seeds of truth A's friction map (96 checks, `identify friction
/// --dynamic --json`): RMS error/SE 1.07, 2 of 96 beyond 3, the worst 4.3 (seed 2,
/// positive: σ0 −0.8 % and F_S +0.7 %, 3 standard deviations of the 24 seeds' own
/// scatter; the σ0 and F_S of one ramp move together). So: 5 per check, and an RMS of
/// at most 2, which standard errors 2× too small on average fail (with calibrated ones
/// the RMS of these 20 checks, about 10 independent ones since the σ0 and F_S of a
/// ramp are correlated, exceeds 1.7 one time in 1000).
const MAX_Z: f64 = 5.0;
const MAX_RMS_Z: f64 = 2.0;

/// One recording's dynamic fit.
struct Case {
    truth: &'static Truth,
    seed: u64,
    rec: PathBuf,
    report: Value,
    /// The rig file `--write-rig` wrote (a copy of the documented rig first).
    written: PathBuf,
}

fn record_and_fit(truth: &'static Truth, seed: u64, dir: &Path) -> Case {
    let rec = shared_recording(truth.virtual_rig, truth.name, FRICTION_MAP, seed, &dir.join("recordings"));
    let written = dir.join(format!("{}-{seed}-written.toml", truth.name));
    std::fs::copy(ufsc(), &written).unwrap();
    let t0 = std::time::Instant::now();
    let report = run_json(
        command("identify")
            .arg("friction")
            .arg(&rec)
            .arg("--rig")
            .arg(ufsc())
            .args(["--dynamic", "--json", "--write-rig"])
            .arg(&written),
        &format!("identify friction --dynamic on truth {} seed {seed}", truth.name),
    );
    eprintln!("truth {} seed {seed}: identify friction --dynamic took {:.1} s", truth.name, t0.elapsed().as_secs_f64());
    Case { truth, seed, rec, report, written }
}

/// Every (truth, seed), two at a time.
fn cases() -> Vec<Case> {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dynamic_friction");
    std::fs::create_dir_all(&dir).unwrap();
    let jobs: Vec<(&'static Truth, u64)> = TRUTHS.iter().flat_map(|t| SEEDS.map(|s| (t, s))).collect();
    let mut out = Vec::new();
    for pair in jobs.chunks(2) {
        let handles: Vec<_> = pair
            .iter()
            .map(|&(t, s)| {
                let dir = dir.clone();
                std::thread::spawn(move || record_and_fit(t, s, &dir))
            })
            .collect();
        out.extend(handles.into_iter().map(|h| h.join().expect("a recording and its fit")));
    }
    out
}

fn truth_friction(t: &Truth) -> model::rig::Friction {
    config::virtual_rig::load(&root().join(t.virtual_rig)).unwrap().truth.rig.friction
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// The largest RMS difference, over the recording's segments that can show the σ1 of
/// `direction` (its breakaway ramps, simulated with its set for both signs of the
/// velocity as the fit does, and the presliding sweeps, with both sets), between the
/// truth's rod simulated on the recorded force with its σ1 and with that σ1 = 0 (mean
/// removed), in units of the position noise: how much the recording can show of it.
fn sigma1_visibility(rec: &Path, truth: &model::rig::Friction, direction: &str) -> f64 {
    let ds = Dataset::open(rec, Some(&ufsc())).unwrap();
    let mut warnings = Vec::new();
    let segs = dy::segments(&ds, truth, &|_| [(1.0, 1.0); 2], &mut warnings).unwrap();
    let set = if direction == "positive" { truth.positive } else { truth.negative };
    let mut worst = 0.0f64;
    let mut noise = Vec::new();
    for s in &segs {
        let with = match s.kind {
            dy::SegmentKind::Presliding => *truth,
            dy::SegmentKind::Breakaway if s.direction.name() == direction => {
                model::rig::Friction { positive: set, negative: set }
            }
            dy::SegmentKind::Breakaway => continue,
        };
        let mut without = with;
        if direction == "positive" || s.kind == dy::SegmentKind::Breakaway {
            without.positive.sigma1 = 0.0;
        }
        if direction == "negative" || s.kind == dy::SegmentKind::Breakaway {
            without.negative.sigma1 = 0.0;
        }
        let a = dy::simulate(s, ds.rig.rig.mass, &with).expect("the truth's rod simulates");
        let b = dy::simulate(s, ds.rig.rig.mass, &without).expect("the truth's rod simulates");
        let d: Vec<f64> = a.iter().zip(&b).map(|(p, q)| p - q).collect();
        let m = d.iter().sum::<f64>() / d.len() as f64;
        let rms = (d.iter().map(|v| (v - m).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
        worst = worst.max(rms);
        if s.kind == dy::SegmentKind::Breakaway {
            noise.extend(s.x.windows(2).map(|w| (w[1] - w[0]) / std::f64::consts::SQRT_2));
        }
    }
    // The position noise: the MAD of the sample-to-sample differences over √2.
    let mut a: Vec<f64> = noise.iter().map(|v| v.abs()).collect();
    a.sort_by(f64::total_cmp);
    let sigma_x = 1.4826 * a[a.len() / 2];
    worst / sigma_x
}

#[test]
fn the_dynamic_fit_recovers_sigma0_and_says_when_sigma1_is_not_identifiable() {
    let t0 = std::time::Instant::now();
    let cases = cases();
    let mut failures = Vec::new();
    let mut z_scores = Vec::new();
    eprintln!("truth seed direction  param   value        se          identified  truth        error    reason");
    for c in &cases {
        let truth = truth_friction(c.truth);
        let d = &c.report["dynamic"];
        assert!(d.is_object(), "truth {} seed {}: no dynamic fit: {}", c.truth.name, c.seed, c.report["warnings"]);
        let written: toml_edit::DocumentMut = std::fs::read_to_string(&c.written).unwrap().parse().unwrap();
        let documented: toml_edit::DocumentMut = std::fs::read_to_string(ufsc()).unwrap().parse().unwrap();
        for dir in DIRECTIONS {
            let set = if dir == "positive" { truth.positive } else { truth.negative };
            for (name, want) in [("sigma0", set.sigma0), ("sigma1", set.sigma1), ("F_S", set.f_s)] {
                let p = &d[dir][name];
                let value = num(&p["value"]).unwrap_or(f64::NAN);
                let se = num(&p["se"]);
                let identified = p["identified"].as_bool().unwrap_or(false);
                let err = (value - want) / want;
                eprintln!(
                    "{}     {}    {dir:9} {name:7} {value:11.4e}  {:11}  {identified:<10}  {want:11.4e}  {:+8.1} %  {}",
                    c.truth.name,
                    c.seed,
                    se.map_or("-".into(), |s| format!("{s:.3e}")),
                    100.0 * err,
                    p["reason"].as_str().unwrap_or("")
                );
                let case = format!("truth {} seed {} {dir} {name}", c.truth.name, c.seed);
                // Standard errors: honest and meaningful wherever a value is claimed.
                let honest_check = name == "sigma0" || (name == "F_S" && c.truth.steady_friction);
                if identified && honest_check {
                    match se {
                        Some(se) if se > 0.0 => {
                            let z = (value - want) / se;
                            z_scores.push(z);
                            if z.abs() > MAX_Z {
                                failures.push(format!("{case}: {:.1} standard errors from the truth", z));
                            }
                            if se > 0.1 * value.abs() {
                                failures.push(format!("{case}: a standard error of {se:.3e} says nothing"));
                            }
                        }
                        _ => failures.push(format!("{case}: identified without a standard error")),
                    }
                }
                match name {
                    "sigma0" => {
                        if !identified {
                            failures.push(format!("{case}: not identified ({})", p["reason"]));
                        } else if err.abs() > 0.2 {
                            failures.push(format!("{case}: {:+.1} % off (limit ±20 %)", 100.0 * err));
                        }
                    }
                    "sigma1" if c.truth.name != "C" => {
                        if identified {
                            failures.push(format!("{case}: called identified at {value:.3e} (truth {want})"));
                        }
                        // The truth's own σ1 does not show: "not identifiable" is the answer.
                        let vis = sigma1_visibility(&c.rec, &truth, dir);
                        eprintln!("{case}: the truth's σ1 moves the simulated x by {vis:.4} σ_x RMS");
                        if vis > 0.1 {
                            failures.push(format!("{case}: the truth's σ1 shows ({vis:.2} σ_x RMS)"));
                        }
                    }
                    "sigma1" => {
                        let vis = sigma1_visibility(&c.rec, &truth, dir);
                        eprintln!("{case}: the truth's σ1 moves the simulated x by {vis:.2} σ_x RMS");
                        if vis < 3.0 {
                            failures.push(format!("{case}: the sweep does not excite σ1 ({vis:.2} σ_x RMS)"));
                        }
                        if !identified {
                            failures.push(format!("{case}: not identified ({})", p["reason"]));
                        } else if !(0.5..=2.0).contains(&(value / want)) {
                            failures.push(format!("{case}: {value:.3e}, not within a factor 2 of {want}"));
                        }
                    }
                    _ => {}
                }
                // --write-rig: σ0 and σ1 written exactly where identified.
                if name != "F_S" {
                    let item = |doc: &toml_edit::DocumentMut| doc["friction"][dir][name].as_str().map(String::from);
                    let (w, doc) = (item(&written), item(&documented));
                    if identified {
                        let got: f64 = w.as_deref().and_then(|s| s.split(' ').next()?.parse().ok()).unwrap_or(f64::NAN);
                        if ((got - value) / value).abs() > 1e-3 {
                            failures.push(format!("{case}: --write-rig wrote {w:?}, the fit {value:.4e}"));
                        }
                    } else if w != doc {
                        failures.push(format!("{case}: not identified but --write-rig wrote {w:?} (was {doc:?})"));
                    }
                }
            }
        }
    }
    // The sweep's position lag and moving mass against the truths'.
    for c in &cases {
        let vr = config::virtual_rig::load(&root().join(c.truth.virtual_rig)).unwrap();
        let lag_truth = vr.truth.sensor("x").and_then(|s| s.response_time).unwrap_or(0.0);
        let p = &c.report["dynamic"]["presliding"];
        let (lag, mass) = (num(&p["position_lag"]["value"]), num(&p["mass"]["value"]));
        let case = format!("truth {} seed {}", c.truth.name, c.seed);
        eprintln!("{case}: position lag {lag:?} s (truth {lag_truth}), mass {mass:?} kg (truth {})", vr.truth.rig.mass);
        match (lag, mass) {
            (Some(l), Some(m)) => {
                if (l - lag_truth).abs() > 0.2e-3 {
                    failures.push(format!("{case}: position lag {l:.3e} s, truth {lag_truth}"));
                }
                if (m / vr.truth.rig.mass - 1.0).abs() > 0.05 {
                    failures.push(format!("{case}: moving mass {m:.2} kg, truth {}", vr.truth.rig.mass));
                }
            }
            _ => failures.push(format!("{case}: no presliding fit: {p}")),
        }
    }
    if !z_scores.is_empty() {
        let rms = (z_scores.iter().map(|z| z * z).sum::<f64>() / z_scores.len() as f64).sqrt();
        eprintln!("{} standard-error checks, RMS error/SE {rms:.2}", z_scores.len());
        if rms > MAX_RMS_Z {
            failures.push(format!("RMS error/SE {rms:.2} over {} checks (limit {MAX_RMS_Z})", z_scores.len()));
        }
    }
    eprintln!("the test took {:.0} s", t0.elapsed().as_secs_f64());
    assert!(failures.is_empty(), "{} failures:\n{}", failures.len(), failures.join("\n"));
}
