//! Truth C (`rigs/virtual/mismatch-deha.toml`): a bench with effects the model does not
//! have — transmitter zero offsets and gain errors, entrained air, gear-pump ripple,
//! friction drifting as the oil warms, valve hysteresis. The tools run as a technician
//! runs them (the documented rig, the command line, `--json`) on the daemon's recordings
//! of that bench. Each identified parameter is either within the tolerance of
//! `identify_truths.rs` or the tool printed the warning that names the effect it cannot
//! separate; and `validate --thresholds` still tells the rig identified there from the
//! documented rig with its friction doubled.

use end_to_end::{command, run_json, run_ok, ufsc, workspace_root as root};
use model::rig::{PumpLeakage, Rig, Valve};
use serde_json::Value;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

#[path = "shared/crossings.rs"]
mod crossings;

const TRUTH: &str = "rigs/virtual/mismatch-deha.toml";

fn truth() -> config::virtual_rig::VirtualRig {
    config::virtual_rig::load(&root().join(TRUTH)).unwrap()
}

/// The recording of `experiment` on truth C with `seed`, made once per test run.
fn recording(experiment: &str, seed: u64) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("mismatch_truth");
    end_to_end::shared_recording(TRUTH, "mismatch", experiment, seed, &dir)
}

/// `identify KIND REC --rig RIG --json [extra]`.
fn identify(kind: &str, rec: &Path, rig: &Path, extra: &[&str]) -> Value {
    run_json(command("identify").arg(kind).arg(rec).arg("--rig").arg(rig).arg("--json").args(extra), kind)
}

fn warnings(j: &Value) -> Vec<String> {
    j["warnings"]
        .as_array()
        .map(|a| a.iter().filter_map(|w| w.as_str().map(String::from)).collect())
        .unwrap_or_default()
}

/// Within `rel` of `want`, or explained by a warning containing `because`. Returns
/// whether it was a miss.
fn within_or_warned(what: &str, got: &Value, want: f64, rel: f64, warned: &[String], because: &str) -> bool {
    let got = got.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {got}"));
    let e = (got - want) / want;
    let miss = e.abs() > rel;
    let explained = warned.iter().any(|w| w.contains(because));
    eprintln!(
        "truth C {what}: {got:.5e}, truth {want:.5e} ({:+.2} %, tolerance ±{} %){}",
        100.0 * e,
        100.0 * rel,
        if miss { format!(" MISS, explained by a warning with {because:?}: {explained}") } else { String::new() }
    );
    assert!(!miss || explained, "{what}: {:+.2} % off and no warning with {because:?}: {warned:?}", 100.0 * e);
    miss
}

const SEEDS: [u64; 2] = [1, 2];

#[test]
fn friction_on_the_mismatch_truth_is_within_tolerance_with_its_drift_and_gains_named() {
    let t = truth();
    let rig: &Rig = &t.truth.rig;
    let offsets: HashMap<String, f64> = t.sensors.iter().map(|s| (s.spec.name.clone(), s.offset)).collect();
    for seed in SEEDS {
        let j = identify("friction", &recording("experiments/friction-map.toml", seed), &ufsc(), &[]);
        let w = warnings(&j);
        // The oil warms during the run: the repeat windows must show it, both ways.
        for dir in ["positive", "negative"] {
            assert!(
                w.iter().any(|s| s.starts_with(&format!("{dir}: the friction changed during the run"))),
                "seed {seed}: the drift of truth C is not reported for {dir}: {w:?}"
            );
        }
        // The tare measured the transmitters' zero offsets (within 0.02 bar).
        for ch in ["p_A", "p_B", "p_C", "p_D"] {
            let got =
                j["tare"]["channels"][ch]["offset"].as_f64().unwrap_or_else(|| panic!("tare {ch}: {}", j["tare"]));
            eprintln!("truth C seed {seed} tare {ch}: {:+.4} bar, truth {:+.4} bar", got / 1e5, offsets[ch] / 1e5);
            assert!((got - offsets[ch]).abs() < 2e3, "tare {ch}: {got} Pa against {} Pa", offsets[ch]);
        }
        // The span phase matched p_B and p_D (gains 1.012 and 0.99): after it both read
        // alike, within 0.05 %; p_A and p_C (no gain error) stay.
        let gain = |ch: &str| t.sensors.iter().find(|s| s.spec.name == ch).map_or(1.0, |s| s.gain);
        let factor = |ch: &str| j["tare"]["span"]["channels"][ch]["factor"].as_f64().unwrap();
        for (a, b) in [("p_A", "p_C"), ("p_B", "p_D")] {
            let (ea, eb) = (gain(a) * factor(a), gain(b) * factor(b));
            eprintln!(
                "truth C seed {seed} span: {a} ×{:.5}, {b} ×{:.5}: gains after {ea:.5}, {eb:.5}",
                factor(a),
                factor(b)
            );
            assert!((ea / eb - 1.0).abs() < 5e-4, "{a}, {b} read alike after the span: {ea} {eb}");
        }
        // The drift fitted along the warm-up the reference windows show: τ within 25 %.
        let drift = "the friction changed during the run";
        for (dir, set) in [("positive", rig.friction.positive), ("negative", rig.friction.negative)] {
            let p = &j[dir];
            let tau = p["drift"]["tau"].as_f64().unwrap_or_else(|| panic!("seed {seed} {dir}: no τ: {}", p["drift"]));
            let want = t.imperfections.friction_drift.expect("truth C drifts").tau;
            eprintln!("truth C seed {seed} {dir} drift: τ = {tau:.1} s, truth {want} s");
            assert!((tau / want - 1.0).abs() < 0.25, "seed {seed} {dir}: τ = {tau} against {want}");
            let name = |k: &str| format!("seed {seed} {dir} {k}");
            // The breakaway search meets the friction of its time: F_S warmed by the
            // truth's law X0·(1 + d·(1 − e^(−t/τ))) at the ramp's end, within 2 %.
            let d = t.imperfections.friction_drift.unwrap();
            let t_end = j["breakaway"][dir]["t"][1].as_f64().unwrap();
            let f_s_then = set.f_s * (1.0 + d.f_s * (1.0 - (-(t_end + d.elapsed_at_start) / d.tau).exp()));
            within_or_warned(&name("breakaway (F_h peak)"), &j["breakaway"][dir]["F"], f_s_then, 0.02, &[], drift);
            // At the recording's start, the truth's cold values: within the tolerances.
            for (k, want, tol) in
                [("F_S", set.f_s, 0.03), ("F_C", set.f_c, 0.03), ("sigma2", set.sigma2, 0.05), ("v_s", set.v_s, 0.10)]
            {
                assert!(
                    !within_or_warned(&name(k), &p[k], want, tol, &[], drift),
                    "{}: outside the tolerance",
                    name(k)
                );
            }
        }
    }
}

#[test]
fn flow_coefficients_and_pump_leakage_on_the_mismatch_truth_name_the_flow_meter() {
    let t = truth();
    let rig = &t.truth.rig;
    let gain = t.sensor("q_m").expect("truth C has the flow meter").gain;
    assert!((gain - 1.0).abs() > 0.01, "truth C's flow meter has a gain error (the test's premise)");
    for seed in SEEDS {
        let j = identify("flow-coefficient", &recording("experiments/flow-coefficient.toml", seed), &ufsc(), &[]);
        let w = warnings(&j);
        assert!(
            w.iter().any(|s| s.contains("the flow meter reads")),
            "seed {seed}: the meter's gain is not named: {w:?}"
        );
        for v in Valve::ALL {
            for (forward, key) in [(true, "k_v_12"), (false, "k_v_21")] {
                let want = rig.valve(v).k_v(forward, rig.fluid.density);
                let what = format!("seed {seed} {} {key}", v.name());
                within_or_warned(&what, &j["valves"][v.name()][key], want, 0.02, &w, "the flow meter reads");
            }
        }
        let j = identify("pump-leakage", &recording("experiments/pump-leakage.toml", seed), &ufsc(), &[]);
        let w = warnings(&j);
        let because = "most likely the flow meter's gain";
        assert!(w.iter().any(|s| s.contains(because)), "seed {seed}: the meter's gain is not named: {w:?}");
        for (i, pump) in rig.pump.pumps.iter().enumerate() {
            let p = &j["pumps"][(i + 1).to_string()];
            let what = |k: &str| format!("seed {seed} P{} {k}", i + 1);
            within_or_warned(&what("D"), &p["D"], pump.displacement, 0.01, &w, because);
            let PumpLeakage::Laminar(k) = pump.leakage else { panic!("truth C's leakage is laminar") };
            within_or_warned(&what("k_leak"), &p["k_leak"], k, 0.05, &w, because);
        }
    }
}

#[test]
fn valve_timings_on_the_mismatch_truth_against_its_own_noise_free_crossings() {
    // The reference is truth C's own bench with its entrained air and backlash: what a
    // perfect tool would measure there (MODEL.md's valve has neither).
    let experiment = "experiments/valve-timing.toml";
    let config::experiment::ExperimentKind::ValveTiming(exp) =
        config::experiment::load(&root().join(experiment)).unwrap().kind
    else {
        panic!("{experiment} is a valve-timing experiment");
    };
    let vr = truth();
    let tau = vr.sensor("p_v1").expect("truth C has the p_v1 transmitter").response_time;
    let want: Vec<[f64; 4]> =
        exp.valves.iter().map(|&v| crossings::true_crossings(&vr.truth.rig, &vr.imperfections, tau, &exp, v)).collect();
    let mut worst: f64 = 0.0;
    for seed in SEEDS {
        let j = identify("valve-timing", &recording(experiment, seed), &ufsc(), &[]);
        let warned = warnings(&j);
        for w in &warned {
            eprintln!("truth C seed {seed}: warning: {w}");
        }
        for (v, want) in exp.valves.iter().zip(&want) {
            for (k, name) in identify::timing::TIMINGS.iter().enumerate() {
                let s = &j["valves"][v.name()][name];
                let got = s["corrected"].as_f64().unwrap_or_else(|| panic!("{} {name}: not corrected: {s}", v.name()));
                let err = got - want[k];
                worst = worst.max(err.abs());
                eprintln!(
                    "truth C seed {seed} {} {name}: {:.3} ms, noise-free crossing {:.3} ms, error {:+.3} ms",
                    v.name(),
                    got * 1e3,
                    want[k] * 1e3,
                    err * 1e3
                );
                assert_eq!(s["n"].as_u64(), Some(exp.cycles as u64), "{} {name}: every edge measured", v.name());
                assert!(err.abs() <= 0.5e-3, "{} {name}: error {:+.3} ms", v.name(), err * 1e3);
            }
        }
    }
    eprintln!("truth C valve timing: worst error {:.3} ms over both seeds", worst * 1e3);
}

#[test]
fn validate_tells_the_rig_identified_on_the_mismatch_truth_from_a_bad_one() {
    let dir = tempfile::tempdir().unwrap();
    // The technician's sequence (rigs/identify-all.sh) on truth C's recordings.
    let identified = dir.path().join("identified.toml");
    std::fs::copy(ufsc(), &identified).unwrap();
    for (kind, experiment, extra) in [
        ("friction", "experiments/friction-map.toml", vec![]),
        ("flow-coefficient", "experiments/flow-coefficient.toml", vec![]),
        ("pump-leakage", "experiments/pump-leakage.toml", vec![]),
        ("valve-timing", "experiments/valve-timing.toml", vec!["--bench-volume", "5e-5", "--bench-flow", "2.3333e-4"]),
    ] {
        let rec = recording(experiment, 1);
        run_ok(
            command("identify")
                .arg(kind)
                .arg(&rec)
                .arg("--rig")
                .arg(&identified)
                .arg("--write-rig")
                .arg(&identified)
                .args(extra),
            &format!("identify {kind} --write-rig on truth C"),
        );
    }
    // The documented rig with every friction force and the viscous friction doubled.
    let doubled = dir.path().join("friction-doubled.toml");
    let mut doc: toml_edit::DocumentMut = std::fs::read_to_string(ufsc()).unwrap().parse().unwrap();
    for set in ["positive", "negative"] {
        for key in ["F_S", "F_C", "sigma2"] {
            let item = &mut doc["friction"][set][key];
            let text = item.as_str().unwrap().to_string();
            let (value, unit) = text.split_once(' ').unwrap();
            *item = toml_edit::value(format!("{} {unit}", 2.0 * value.parse::<f64>().unwrap()));
        }
    }
    std::fs::write(&doubled, doc.to_string()).unwrap();
    let recs = [recording("experiments/position-noload.toml", 1), recording("experiments/position-load.toml", 1)];
    let validate = |rig: &Path| {
        command("validate")
            .args(&recs)
            .arg("--rig")
            .arg(rig)
            .arg("--thresholds")
            .arg(root().join("datasets/thresholds.toml"))
            .output()
            .unwrap()
    };
    let good = validate(&identified);
    eprintln!("identified rig:\n{}", String::from_utf8_lossy(&good.stdout));
    assert!(good.status.success(), "the rig identified on truth C fails: {}", String::from_utf8_lossy(&good.stderr));
    let bad = validate(&doubled);
    eprintln!("friction doubled:\n{}", String::from_utf8_lossy(&bad.stdout));
    assert!(!bad.status.success(), "the documented rig with friction doubled passes on truth C");
}
