//! `identify friction` beyond the steady-state map: the dynamic LuGre fit (σ0, σ1)
//! on recordings this daemon makes on the virtual rig — truths A (UFSC) and B
//! (rebuilt bench), σ0 = 5e6 N/m and σ1 = 0.1 N·s/m (σ1 has no measurable effect:
//! the right answer is "not identifiable"), and a copy of truth A with σ0 = 3e6 N/m,
//! σ1 = 1.2e4 N·s/m — and the steady-state map against the plain baseline
//! (`baselines/friction.rs`) on those recordings and on a partly-steady recording
//! written here as another acquisition program would (FORMAT.md layout, other window
//! lengths, windows steady only in their second half or in a middle part).

#[path = "baselines/friction.rs"]
mod friction_baseline;

use end_to_end::{daq, ufsc, workspace_root as root};
use identify::input::Dataset;
use identify::Report as _;
// NOTE: not yet compiled (the end-to-end crate's daq build did not finish before the
// deadline); register it in tests/Cargo.toml after a `cargo test -p end-to-end
// --test friction_dynamic --no-run`.
use model::rig::{LuGreSet, Rig};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

const SEEDS: [u64; 2] = [1, 2];
const FRICTION_MAP: &str = "experiments/friction-map.toml";

/// The truths: name and virtual-rig file.
fn truths() -> Vec<(&'static str, PathBuf)> {
    vec![
        ("A", root().join("rigs/virtual/ufsc-deha.toml")),
        ("B", root().join("rigs/virtual/rebuilt-deha.toml")),
        ("C", damped_copy()),
    ]
}

/// Truth A with σ0 = 3e6 N/m and σ1 = 1.2e4 N·s/m in both directions (and its
/// sensor models copied next to it).
fn damped_copy() -> PathBuf {
    static P: OnceLock<PathBuf> = OnceLock::new();
    P.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("friction_dynamic");
        std::fs::create_dir_all(&dir).unwrap();
        let src = root().join("rigs/virtual/ufsc-deha.toml");
        let text = std::fs::read_to_string(&src).unwrap();
        assert_eq!(text.matches("sigma0 = \"5e6 N/m\"").count(), 2);
        assert_eq!(text.matches("sigma1 = \"0.1 N*s/m\"").count(), 2);
        let text = text
            .replace("sigma0 = \"5e6 N/m\"", "sigma0 = \"3e6 N/m\"")
            .replace("sigma1 = \"0.1 N*s/m\"", "sigma1 = \"1.2e4 N*s/m\"");
        let out = dir.join("damped-deha.toml");
        std::fs::write(&out, text).unwrap();
        std::fs::copy(config::virtual_rig::sensors_path(&src), config::virtual_rig::sensors_path(&out)).unwrap();
        out
    })
    .clone()
}

fn truth_rig(virtual_rig: &Path) -> Rig {
    config::virtual_rig::load(virtual_rig).unwrap().truth.rig
}

/// The friction map on `virtual_rig` with `seed`, recorded once per test binary.
fn recording(name: &'static str, virtual_rig: &Path, seed: u64) -> PathBuf {
    type Made = HashMap<(&'static str, u64), Arc<OnceLock<PathBuf>>>;
    static MADE: OnceLock<Mutex<Made>> = OnceLock::new();
    let slot = {
        let mut made = MADE.get_or_init(Default::default).lock().unwrap();
        Arc::clone(made.entry((name, seed)).or_default())
    };
    slot.get_or_init(|| {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("friction_dynamic");
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join(format!("{name}-friction-map-{seed}.mcap"));
        let _ = std::fs::remove_file(&out);
        let o = daq()
            .current_dir(root())
            .args(["run", "--rig", "rigs/ufsc-deha.toml", "--virtual-rig"])
            .arg(virtual_rig)
            .args(["--experiment", FRICTION_MAP, "--out"])
            .arg(&out)
            .args(["--speed", "max", "--seed", &seed.to_string()])
            .output()
            .unwrap();
        assert!(o.status.success(), "daq run ({name}): {}", String::from_utf8_lossy(&o.stderr));
        out
    })
    .clone()
}

/// All recordings of the three truths and two seeds, made two at a time.
fn all_recordings() -> Vec<(&'static str, PathBuf, u64, PathBuf)> {
    let jobs: Vec<(&'static str, PathBuf, u64)> =
        truths().into_iter().flat_map(|(n, p)| SEEDS.map(|s| (n, p.clone(), s))).collect();
    std::thread::scope(|sc| {
        let hs: Vec<_> = jobs
            .chunks(jobs.len().div_ceil(2))
            .map(|c| {
                sc.spawn(move || c.iter().map(|(n, p, s)| (*n, p.clone(), *s, recording(n, p, *s))).collect::<Vec<_>>())
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    })
}

fn dataset(path: &Path) -> Dataset {
    Dataset::open(path, Some(&ufsc())).unwrap()
}

#[test]
fn sigma0_and_sigma1_from_the_transients_of_three_truths() {
    let mut failures = Vec::new();
    for (name, vr, seed, rec) in all_recordings() {
        let truth = truth_rig(&vr);
        let r = identify::friction::identify(&dataset(&rec), &Default::default()).unwrap();
        let j = r.to_json();
        let d = &j["dynamic"];
        assert!(d.is_object(), "{name} seed {seed}: no dynamic fit: {:?}", r.warnings);
        eprintln!(
            "{name} seed {seed}: x RMSE {:.2} µm, σ_x {:.2} µm, χ²_red {:.2}, τ {:.1}, {} segments",
            d["x_rmse"].as_f64().unwrap() * 1e6,
            d["sigma_x"].as_f64().unwrap() * 1e6,
            d["chi2_red"].as_f64().unwrap(),
            d["inflation"].as_f64().unwrap(),
            d["segments"].as_array().unwrap().len()
        );
        for (dir, set) in [("positive", truth.friction.positive), ("negative", truth.friction.negative)] {
            let p = &d[dir];
            let s0 = &p["sigma0"];
            let s1 = &p["sigma1"];
            eprintln!(
                "{name} seed {seed} {dir}: sigma0 {} (se {}, fitted {}, truth {:.3e}, {}), sigma1 {} (se {}, fitted {}, truth {}, {}), F_S {} (truth {})",
                s0["value"], s0["se"], s0["fitted"], set.sigma0, s0["reason"], s1["value"], s1["se"], s1["fitted"], set.sigma1, s1["reason"],
                p["F_S"]["value"], set.f_s
            );
            if s0["identified"] != Value::Bool(true) {
                failures.push(format!("{name} seed {seed} {dir}: sigma0 not identified: {}", s0["reason"]));
            } else {
                let e = s0["value"].as_f64().unwrap() / set.sigma0 - 1.0;
                if e.abs() > 0.2 {
                    failures.push(format!("{name} seed {seed} {dir}: sigma0 off by {:+.1} %", 100.0 * e));
                }
            }
            if set.sigma1 < 1.0 {
                if s1["identified"] != Value::Bool(false) {
                    failures.push(format!("{name} seed {seed} {dir}: sigma1 = 0.1 called identified: {s1}"));
                }
            } else if s1["identified"] != Value::Bool(true) {
                failures.push(format!(
                    "{name} seed {seed} {dir}: sigma1 = {} not identified: {}",
                    set.sigma1, s1["reason"]
                ));
            } else {
                let q = s1["value"].as_f64().unwrap() / set.sigma1;
                if !(0.5..=2.0).contains(&q) {
                    failures.push(format!("{name} seed {seed} {dir}: sigma1 off by a factor {q:.2}"));
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// (parameter, tolerance) of the acceptance.
const TOL: [(&str, f64); 4] = [("F_S", 0.03), ("F_C", 0.03), ("v_s", 0.10), ("sigma2", 0.05)];

/// Worst relative error over the directions of the tool and of the baseline per
/// parameter; checks the acceptance rule and prints the table row.
fn compare(tag: &str, ds: &Dataset, truth: &Rig, failures: &mut Vec<String>) {
    let r = identify::friction::identify(ds, &Default::default()).unwrap();
    for w in &r.warnings {
        eprintln!("{tag}: warning: {w}");
    }
    let base = friction_baseline::fit(ds);
    let sets: [LuGreSet; 2] = [truth.friction.positive, truth.friction.negative];
    let mut row = format!("{tag:>16}");
    for (k, (name, tol)) in TOL.iter().enumerate() {
        let (mut tool, mut bl) = (0.0f64, 0.0f64);
        for (d, set) in sets.iter().enumerate() {
            let want = [set.f_s, set.f_c, set.v_s, set.sigma2][k];
            let f = if d == 0 { r.positive.as_ref() } else { r.negative.as_ref() };
            let got = f.map_or(f64::NAN, |f| [f.f_s, f.f_c, f.v_s, f.sigma2][k]);
            let b = [base[d].0, base[d].1, base[d].2, base[d].3][k];
            tool = tool.max(((got - want) / want).abs());
            bl = bl.max(((b - want) / want).abs());
            if !got.is_finite() {
                tool = f64::INFINITY;
            }
            if !b.is_finite() {
                bl = f64::INFINITY;
            }
        }
        row += &format!(" | {name} tool {:6.2} % base {:6.2} %", 100.0 * tool, 100.0 * bl);
        let ok = tool <= 0.5 * bl || (bl <= 0.25 * tol && tool <= *tol);
        if !ok {
            failures.push(format!(
                "{tag} {name}: tool {:.2} % against the baseline's {:.2} %",
                100.0 * tool,
                100.0 * bl
            ));
        }
    }
    for (d, set) in sets.iter().enumerate() {
        let dir =
            if d == 0 { identify::friction::Direction::Positive } else { identify::friction::Direction::Negative };
        if let Some(b) = r.breakaway(dir).and_then(|b| b.f_measured) {
            let e = (b - set.f_s) / set.f_s;
            row += &format!(" | breakaway {} {:+.2} %", dir.name(), 100.0 * e);
            if e.abs() > 0.02 {
                failures.push(format!("{tag} breakaway {}: {:+.2} %", dir.name(), 100.0 * e));
            }
        }
    }
    eprintln!("{row}");
}

#[test]
fn steady_map_against_the_plain_baseline_on_the_virtual_rig() {
    let mut failures = Vec::new();
    for (name, vr, seed, rec) in all_recordings().into_iter().filter(|r| r.0 != "C") {
        compare(&format!("{name} seed {seed}"), &dataset(&rec), &truth_rig(&vr), &mut failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

mod foreign {
    //! A friction recording as another acquisition program writes it.
    use model::circuits::friction_bench::{FrictionBench, FrictionBenchSetup};
    use model::components::lugre::steady_state_force;
    use model::rig::Rig;
    use recording::{
        rfc3339_from_unix_ns, Attachment, Backend, Event, EventKind, RecordingWriter, RunMetadata, Sensors, Software,
    };
    use std::path::Path;

    /// Deterministic Gaussian noise (splitmix64 + Box–Muller).
    struct Rng(u64);
    impl Rng {
        fn uniform(&mut self) -> f64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            let (u, v) = (self.uniform().max(1e-300), self.uniform());
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    /// How the window's force is driven: steady all through, only in the second half
    /// (a slow ramp first), or only in a middle part (ramp up, hold, ramp down).
    #[derive(Clone, Copy, PartialEq)]
    pub enum Shape {
        Whole,
        SecondHalf,
        Middle,
    }

    /// Speeds [m/s], window lengths [s] and shapes: other lengths than the daemon's,
    /// several windows steady only in part.
    pub const WINDOWS: [(f64, f64, Shape); 11] = [
        (0.004, 1.6, Shape::Whole),
        (0.007, 1.4, Shape::SecondHalf),
        (0.011, 1.2, Shape::Whole),
        (0.017, 1.2, Shape::Middle),
        (0.025, 1.0, Shape::SecondHalf),
        (0.035, 0.9, Shape::Whole),
        (0.05, 0.9, Shape::Middle),
        (0.07, 0.8, Shape::SecondHalf),
        (0.09, 0.8, Shape::Whole),
        (0.12, 0.7, Shape::Middle),
        (0.16, 0.6, Shape::Whole),
    ];

    /// Writes the recording: channels x, p_A..p_D only (in another order), 1 kHz,
    /// noise of `seed` (x 5 µm, pressures 0.05 bar), the documented rig attached.
    pub fn write(truth: &Rig, path: &Path, seed: u64) {
        let a = truth.cylinder.areas;
        let (a_f, a_b) = (a[0] + a[2], a[1] + a[3]);
        let s3: f64 = a.iter().map(|x| x.powi(3)).sum();
        let p0 = 20e5;
        let channels: Vec<String> = ["x", "p_D", "p_C", "p_B", "p_A"].iter().map(|s| s.to_string()).collect();
        let meta = RunMetadata {
            operator: "other".into(),
            started_utc: rfc3339_from_unix_ns(1_750_000_000_000_000_000),
            host: "labview-pc".into(),
            software: Software { name: "other-daq".into(), version: "3.1".into(), git: "none".into() },
            backend: Backend::Sim,
            seed: Some(seed),
            experiment: "friction-map".into(),
            rig: "ufsc-deha".into(),
            extra: Default::default(),
        };
        let rig_text = std::fs::read_to_string(end_to_end::ufsc()).unwrap();
        let mut w = RecordingWriter::create(path, &meta, &[Attachment::toml("rig.toml", rig_text)], &channels).unwrap();
        let mut rng = Rng(seed.wrapping_mul(7919) + 11);
        let mut i: u64 = 0;
        let mut sample = |w: &mut RecordingWriter, s: [f64; 5], rng: &mut Rng| {
            let t = i as f64 * 1e-3;
            let row = [
                s[4] + 5e-6 * rng.normal(),
                s[3] + 0.05e5 * rng.normal(),
                s[2] + 0.05e5 * rng.normal(),
                s[1] + 0.05e5 * rng.normal(),
                s[0] + 0.05e5 * rng.normal(),
            ];
            w.push_waiting(Sensors::new(i, t, &row));
            i += 1;
            t
        };
        w.push_waiting(Event::new(0.0, EventKind::RunStart, "friction-map"));
        for (k, &(speed, dur, shape)) in WINDOWS.iter().flat_map(|w| [w, w]).enumerate() {
            let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
            let v = dir * speed;
            let kf = a[0] * speed / 4e5f64.sqrt();
            let f = steady_state_force(&truth.friction, v);
            let (p_ac, p_bd) = if dir > 0.0 {
                ((f + a_b * p0 + s3 * (v / kf).powi(2)) / a_f, p0)
            } else {
                (p0, (a_f * p0 + s3 * (v / kf).powi(2) - f) / a_b)
            };
            let rest = (p0, p0 * a_f / a_b);
            let x0 = 0.1 - dir * 0.04;
            let mut b = FrictionBench::new(truth, FrictionBenchSetup { supply_k: kf }, x0, p0, Default::default());
            let state = |b: &FrictionBench| {
                let s = b.state();
                [s.p_chambers[0], s.p_chambers[1], s.p_chambers[2], s.p_chambers[3], s.x]
            };
            b.set_pressures(rest.0, rest.1);
            for _ in 0..120 {
                let t = b.integ.t + 1e-3;
                b.advance(t).unwrap();
                sample(&mut w, state(&b), &mut rng);
            }
            let t_start = i as f64 * 1e-3;
            let data = serde_json::json!({"experiment": "friction", "direction": if dir > 0.0 { "+" } else { "-" }});
            let mut ev = Event::new(t_start, EventKind::PhaseStart, "map point");
            ev.data = data.as_object().unwrap().clone();
            w.push_waiting(ev);
            let n = (dur * 1000.0) as usize;
            // Force between rest (0) and the target (1) over the window.
            let level = |j: usize| -> f64 {
                let u = j as f64 / n as f64;
                match shape {
                    Shape::Whole => 1.0,
                    Shape::SecondHalf => (0.6 + 0.4 * u / 0.5).min(1.0),
                    Shape::Middle => {
                        if u < 0.3 {
                            0.6 + 0.4 * u / 0.3
                        } else if u < 0.7 {
                            1.0
                        } else {
                            1.0 - 0.35 * (u - 0.7) / 0.3
                        }
                    }
                }
            };
            let mut t_end = t_start;
            for j in 0..n {
                let l = level(j);
                // Interpolate the hydraulic force: the working side's pressure moves.
                if dir > 0.0 {
                    b.set_pressures(rest.0 + l * (p_ac - rest.0), p_bd);
                } else {
                    b.set_pressures(p_ac, rest.1 + l * (p_bd - rest.1));
                }
                let t = b.integ.t + 1e-3;
                b.advance(t).unwrap();
                t_end = sample(&mut w, state(&b), &mut rng);
            }
            let mut ev = Event::new(t_end, EventKind::PhaseEnd, "map point");
            ev.data = data.as_object().unwrap().clone();
            w.push_waiting(ev);
        }
        w.push_waiting(Event::new(i as f64 * 1e-3, EventKind::RunEnd, "friction-map"));
        w.finish().unwrap();
    }
}

#[test]
fn partly_steady_foreign_recording_beats_the_baseline() {
    let truth = truth_rig(&root().join("rigs/virtual/ufsc-deha.toml"));
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for seed in SEEDS {
        let p = dir.path().join(format!("foreign-{seed}.mcap"));
        foreign::write(&truth, &p, seed);
        let ds = dataset(&p);
        let r = identify::friction::identify(&ds, &Default::default()).unwrap();
        let used = r.points.len();
        let skipped: Vec<&String> = r.warnings.iter().filter(|w| w.contains("skipped")).collect();
        assert!(skipped.is_empty(), "seed {seed}: windows skipped: {skipped:?}");
        assert_eq!(used, 2 * foreign::WINDOWS.len(), "seed {seed}: every window contributes");
        compare(&format!("foreign seed {seed}"), &ds, &truth, &mut failures);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
