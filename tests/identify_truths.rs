//! The identification tools (issue 5) on recordings this daemon makes on the virtual
//! rig, for two truths — the UFSC virtual rig and a clearly different rebuilt bench
//! (`rigs/virtual/rebuilt-deha.toml`) — and two noise seeds each: the recovered
//! parameters against the truth the daemon simulated, within the tolerances.
//!
//! The daemon runs as the lab runs it (`daq run --rig rigs/ufsc-deha.toml
//! --virtual-rig V --seed N`); the tools get the documented rig only. The truth is
//! read here, by the test. Valve timings are compared with the crossing times of the
//! noise-free transmitter signal, computed here by simulating the daemon's valve-timing
//! bench at 10 µs resolution (the valve model's delay and ω are not 10/90 % times).

use config::experiment::ExperimentKind;
use daq::backend::sim::SimBackend;
use end_to_end::{ufsc, workspace_root as root};
use identify::input::Dataset;
use identify::Report as _;
use model::rig::{PumpLeakage, Rig, Valve};
use serde_json::Value;
use std::path::{Path, PathBuf};

#[path = "shared/crossings.rs"]
mod crossings;
use crossings::true_crossings;

/// One truth: its virtual-rig file.
struct Truth {
    name: &'static str,
    virtual_rig: &'static str,
}

const TRUTHS: [Truth; 2] = [
    Truth { name: "ufsc", virtual_rig: "rigs/virtual/ufsc-deha.toml" },
    Truth { name: "rebuilt", virtual_rig: "rigs/virtual/rebuilt-deha.toml" },
];
/// The one friction map for every bench: it searches the breakaway force itself.
const FRICTION_MAP: &str = "experiments/friction-map.toml";
const SEEDS: [u64; 2] = [1, 2];

impl Truth {
    fn load(&self) -> config::virtual_rig::VirtualRig {
        config::virtual_rig::load(&root().join(self.virtual_rig)).unwrap()
    }
}

/// `daq run` of `experiment` on the truth's virtual rig with `seed`, into `dir`.
fn record_into(truth: &Truth, experiment: &str, seed: u64, dir: &Path) -> PathBuf {
    end_to_end::record_virtual(truth.virtual_rig, truth.name, experiment, seed, dir)
}

/// The recording of `experiment` on the truth with `seed`, made once per test run and
/// shared by the tests that need it (in cargo's temporary directory for this test).
fn recording(truth: &Truth, experiment: &str, seed: u64) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("identify_truths");
    end_to_end::shared_recording(truth.virtual_rig, truth.name, experiment, seed, &dir)
}

/// The tool's JSON report on `path` (the documented rig gives areas and geometry).
fn dataset(path: &Path) -> Dataset {
    Dataset::open(path, Some(&ufsc())).unwrap()
}

fn within(what: &str, got: &Value, want: f64, rel: f64) {
    let got = got.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {got}"));
    let e = (got - want) / want;
    eprintln!("{what}: {got:.6e}, truth {want:.6e} ({:+.2} %)", 100.0 * e);
    assert!(e.abs() <= rel, "{what}: {got} against the truth {want}: {:+.2} % (limit ±{} %)", 100.0 * e, 100.0 * rel);
}

/// `check(truth, its rig, seed, dataset)` on the recording of `experiment(truth)`, for
/// every truth and seed.
fn each_truth_and_seed(experiment: impl Fn(&Truth) -> &'static str, check: impl Fn(&Truth, &Rig, u64, &Dataset)) {
    for truth in &TRUTHS {
        let t = truth.load().truth.rig;
        for seed in SEEDS {
            check(truth, &t, seed, &dataset(&recording(truth, experiment(truth), seed)));
        }
    }
}

#[test]
fn friction_for_two_truths_and_two_seeds() {
    // The same experiment file on both truths (breakaway 799/763 N and 640/600 N): the
    // breakaway search finds each bench's static force within 2 %, both the daemon's
    // (from the rod's motion) and the tool's (peak of the measured F_h on the ramp).
    each_truth_and_seed(
        |_| FRICTION_MAP,
        |truth, t, seed, data| {
            let r = identify::friction::identify(data, &Default::default()).unwrap();
            for w in &r.warnings {
                eprintln!("{} seed {seed}: warning: {w}", truth.name);
            }
            let j = r.to_json();
            for (dir, set) in [("positive", t.friction.positive), ("negative", t.friction.negative)] {
                let p = &j[dir];
                let name = |k: &str| format!("{} seed {seed} {dir} {k}", truth.name);
                let b = &j["breakaway"][dir];
                within(&name("breakaway (daq)"), &b["F_daq"], set.f_s, 0.02);
                within(&name("breakaway (F_h peak)"), &b["F"], set.f_s, 0.02);
                within(&name("F_S"), &p["F_S"], set.f_s, 0.03);
                within(&name("F_C"), &p["F_C"], set.f_c, 0.03);
                within(&name("sigma2"), &p["sigma2"], set.sigma2, 0.05);
                within(&name("v_s"), &p["v_s"], set.v_s, 0.10);
            }
        },
    );
}

#[test]
fn flow_coefficients_for_two_truths_and_two_seeds() {
    each_truth_and_seed(
        |_| "experiments/flow-coefficient.toml",
        |truth, t, seed, data| {
            let j = identify::flow::identify(data).unwrap().to_json();
            for v in Valve::ALL {
                for (forward, key) in [(true, "k_v_12"), (false, "k_v_21")] {
                    let want = t.valve(v).k_v(forward, t.fluid.density);
                    let what = format!("{} seed {seed} {} {key}", truth.name, v.name());
                    within(&what, &j["valves"][v.name()][key], want, 0.02);
                }
            }
        },
    );
}

#[test]
fn pump_displacement_and_leakage_for_two_truths_and_two_seeds() {
    each_truth_and_seed(
        |_| "experiments/pump-leakage.toml",
        |truth, t, seed, data| {
            let j = identify::leakage::identify(data).unwrap().to_json();
            for (i, pump) in t.pump.pumps.iter().enumerate() {
                let p = &j["pumps"][(i + 1).to_string()];
                let what = |k: &str| format!("{} seed {seed} P{} {k}", truth.name, i + 1);
                within(&what("D"), &p["D"], pump.displacement, 0.01);
                let PumpLeakage::Laminar(k) = pump.leakage else { panic!("both truths' leakage is laminar") };
                within(&what("k_leak"), &p["k_leak"], k, 0.05);
            }
        },
    );
}

#[test]
fn valve_timings_for_two_truths_and_two_seeds_against_the_noise_free_crossings() {
    let experiment = "experiments/valve-timing.toml";
    let ExperimentKind::ValveTiming(exp) = config::experiment::load(&root().join(experiment)).unwrap().kind else {
        panic!("{experiment} is a valve-timing experiment");
    };
    let mut worst: f64 = 0.0;
    for truth in &TRUTHS {
        let vr = truth.load();
        let tau = vr.sensor("p_v1").expect("the virtual rig has the p_v1 transmitter").response_time;
        let want: Vec<[f64; 4]> =
            exp.valves.iter().map(|&v| true_crossings(&vr.truth.rig, &vr.imperfections, tau, &exp, v)).collect();
        for seed in SEEDS {
            let f = recording(truth, experiment, seed);
            let r = identify::timing::identify(&dataset(&f)).unwrap();
            for w in &r.warnings {
                eprintln!("{} seed {seed}: warning: {w}", truth.name);
            }
            let j = r.to_json();
            for (v, want) in exp.valves.iter().zip(&want) {
                for (k, name) in identify::timing::TIMINGS.iter().enumerate() {
                    let s = &j["valves"][v.name()][name];
                    let got =
                        s["corrected"].as_f64().unwrap_or_else(|| panic!("{} {name}: not corrected: {s}", v.name()));
                    let err = got - want[k];
                    worst = worst.max(err.abs());
                    eprintln!(
                        "{} seed {seed} {} {name}: {:.3} ms (n {}), noise-free crossing {:.3} ms, error {:+.3} ms",
                        truth.name,
                        v.name(),
                        got * 1e3,
                        s["n"],
                        want[k] * 1e3,
                        err * 1e3
                    );
                    assert_eq!(s["n"].as_u64(), Some(exp.cycles as u64), "{} {name}: every edge measured", v.name());
                    assert!(err.abs() <= 0.5e-3, "{} {} {name}: error {:+.3} ms", truth.name, v.name(), err * 1e3);
                }
            }
        }
    }
    eprintln!("valve timing: worst error {:.3} ms over both truths and seeds", worst * 1e3);
}

#[test]
fn friction_standard_errors_are_honest_over_seeds_of_the_daemons_recordings() {
    // Twelve noise seeds of the same truth: the spread of each estimate against the
    // standard error the tool reports (root mean square over the seeds).
    let dir = tempfile::tempdir().unwrap();
    let truth = &TRUTHS[0];
    let seeds: Vec<u64> = (10..22).collect();
    let (mut est, mut se): (Vec<[f64; 8]>, Vec<[f64; 8]>) = (Vec::new(), Vec::new());
    for &seed in &seeds {
        let f = record_into(truth, FRICTION_MAP, seed, dir.path());
        let r = identify::friction::identify(&dataset(&f), &Default::default()).unwrap();
        let (a, b) = (r.positive.unwrap(), r.negative.unwrap());
        est.push([a.f_s, a.f_c, a.v_s, a.sigma2, b.f_s, b.f_c, b.v_s, b.sigma2]);
        let (x, y) = (&a.stderr, &b.stderr);
        se.push([x[0], x[1], x[2], x[3], y[0], y[1], y[2], y[3]]);
        std::fs::remove_file(&f).unwrap();
    }
    let names = ["+F_S", "+F_C", "+v_s", "+sigma2", "-F_S", "-F_C", "-v_s", "-sigma2"];
    let n = seeds.len() as f64;
    let mut bad = Vec::new();
    for (k, name) in names.iter().enumerate() {
        let m = est.iter().map(|e| e[k]).sum::<f64>() / n;
        let spread = (est.iter().map(|e| (e[k] - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let reported = (se.iter().map(|s| s[k] * s[k]).sum::<f64>() / n).sqrt();
        let ratio = spread / reported;
        eprintln!(
            "{name}: spread over {n} seeds {spread:.3e}, reported standard error {reported:.3e}, ratio {ratio:.2}"
        );
        if !(0.5..=2.0).contains(&ratio) {
            bad.push(format!("{name}: spread/stderr = {ratio:.2}"));
        }
    }
    assert!(bad.is_empty(), "{bad:?}");
}

#[test]
fn valve_timing_write_back_recovers_each_truths_delays_and_omega() {
    // The technician's sequence (rigs/identify-all.sh): flow coefficients into the rig
    // file, then the valve timings with the bench's volume and flow given. The model's
    // delay and ω follow from pressure-based times only through the bench's hydraulic
    // capacitance V/β, so the rig file gets the truth's β here (no experiment of
    // MODEL.md §7 identifies it; with the documented β the LCU valves' ω come out
    // 15-25 % low on the UFSC truth).
    let experiment = "experiments/valve-timing.toml";
    let ExperimentKind::ValveTiming(exp) = config::experiment::load(&root().join(experiment)).unwrap().kind else {
        panic!("{experiment} is a valve-timing experiment");
    };
    let volume = SimBackend::timing_setup(exp.flow, exp.bypass_pressure).volume;
    let dir = tempfile::tempdir().unwrap();
    for truth in &TRUTHS {
        let t = truth.load().truth.rig;
        let rig = dir.path().join(format!("{}.toml", truth.name));
        let documented = std::fs::read_to_string(root().join("rigs/ufsc-deha.toml")).unwrap();
        assert!(documented.contains("bulk_modulus = \"1.3e9 Pa\""));
        let text = documented
            .replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")
            .replace("bulk_modulus = \"1.3e9 Pa\"", &format!("bulk_modulus = {}", t.fluid.bulk_modulus));
        std::fs::write(&rig, text).unwrap();
        let open = |f: &Path| Dataset::open(f, Some(&rig)).unwrap();
        let flow = recording(truth, "experiments/flow-coefficient.toml", 1);
        identify::flow::identify(&open(&flow)).unwrap().write_rig(&rig).unwrap();
        let timing = recording(truth, experiment, 1);
        let bench = identify::timing::BenchKnown { volume: Some(volume), flow: Some(exp.flow) };
        let r = identify::timing::identify_with(&open(&timing), bench).unwrap();
        r.write_rig(&rig).unwrap();
        let written = config::rigfile::load(&rig).unwrap().rig;
        let mut z_omega = Vec::new();
        for &v in &exp.valves {
            let (got, want) = (written.valve(v), t.valve(v));
            for (what, g, w) in [("t_SOD", got.t_sod, want.t_sod), ("t_SCD", got.t_scd, want.t_scd)] {
                eprintln!("{} {} {what}: {:.3} ms, truth {:.3} ms", truth.name, v.name(), g * 1e3, w * 1e3);
                assert!((g - w).abs() <= 0.5e-3, "{} {} {what}: {g} against the truth {w}", truth.name, v.name());
            }
            for (what, g, w) in
                [("omega_on", got.omega_on, want.omega_on), ("omega_off", got.omega_off, want.omega_off)]
            {
                let e = (g - w) / w;
                // ω's standard error, from the 10–90 % time's (the bench volume given).
                let (m, se) = r.model_edge(v.name(), what == "omega_on").expect("a matched edge");
                assert!(((m.omega - g) / g).abs() < 1e-3, "{what}: the report's {} against the written {g}", m.omega);
                let se = se.unwrap_or_else(|| panic!("{} {} {what}: no standard error", truth.name, v.name()));
                z_omega.push((g - w) / se);
                eprintln!(
                    "{} {} {what}: {g:.1} ± {se:.1} rad/s, truth {w:.1} rad/s ({:+.1} %, {:+.1} SE)",
                    truth.name,
                    v.name(),
                    100.0 * e,
                    (g - w) / se
                );
                // 15 %: the closing edge of a fast LCU valve is dominated by the bench's
                // V/β and the transmitter, so ω_off follows from a few hundredths of a
                // millisecond and scatters with the noise (rebuilt ω_off 2700 rad/s:
                // −8 … +4 %). It was 9–16 % low on every such valve while the delay and ω
                // were matched one after the other (issue 17); they are matched together.
                assert!(e.abs() <= 0.15, "{} {} {what}: {g} against the truth {w}", truth.name, v.name());
            }
        }
        let rms = (z_omega.iter().map(|z| z * z).sum::<f64>() / z_omega.len() as f64).sqrt();
        let worst = z_omega.iter().fold(0.0f64, |m, z| m.max(z.abs()));
        eprintln!("{}: ω error/SE RMS {rms:.2}, worst {worst:.1} over {} edges", truth.name, z_omega.len());
        // Each standard error rests on the scatter of five edges (a t distribution with
        // four degrees of freedom: RMS √2 when calibrated, and heavy tails, so no bound
        // per edge). Measured: RMS 1.25 (UFSC), 1.48 (rebuilt).
        assert!(rms <= 3.0, "{}: ω's standard errors are too small (RMS error/SE {rms:.2})", truth.name);
    }
}
