//! The tare phase end to end: the daemon records it on the virtual rig, and
//! `identify` measures the transmitters' zero offsets there and removes them.
//!
//! The virtual rig's sensors have no offsets, so on a clean recording every measured
//! offset must be zero within its standard error (which also checks that the tare
//! is truly at rest). The recording is then rewritten, as another program would write
//! it (the `recording` crate's reader and writer), with known offsets added to some
//! rest channels: identify must measure them, and its fit must be as close to the
//! truth as on the clean recording (and, for the flow coefficients, clearly worse
//! without the correction: the offsets matter). Rewritten without its tare phase
//! (an older recording), the report says the offsets were not removed.

use end_to_end::{command, daq, run_json, ufsc, workspace_root as root};
use identify::input::Dataset;
use identify::tare::NO_TARE;
use identify::Report as _;
use model::rig::{PumpLeakage, Valve};
use recording::{Message, Recording, RecordingWriter, Sensors};
use serde_json::Value;
use std::path::{Path, PathBuf};

const VIRTUAL_RIG: &str = "rigs/virtual/ufsc-deha.toml";

fn dir() -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join("tare");
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `daq run` of the experiment file `experiment` (absolute, or relative to the
/// workspace) on the UFSC virtual rig, seed 1.
fn record(experiment: &Path, name: &str) -> PathBuf {
    let out = dir().join(format!("{name}.mcap"));
    let _ = std::fs::remove_file(&out);
    let o = daq()
        .current_dir(root())
        .args(["run", "--rig", "rigs/ufsc-deha.toml", "--virtual-rig", VIRTUAL_RIG, "--experiment"])
        .arg(experiment)
        .arg("--out")
        .arg(&out)
        .args(["--speed", "max", "--seed", "1"])
        .output()
        .unwrap();
    assert!(o.status.success(), "daq run {}: {}", experiment.display(), String::from_utf8_lossy(&o.stderr));
    out
}

/// Copies `src` to `name`.mcap, adding `offsets` (channel, SI) to the sensor samples
/// and dropping the tare phase's events unless `keep_tare`.
fn rewrite(src: &Path, name: &str, offsets: &[(&str, f64)], keep_tare: bool) -> PathBuf {
    rewrite_scaled(src, name, offsets, &[], keep_tare)
}

/// [`rewrite`], also multiplying the samples of the channels in `gains` (a gain error).
fn rewrite_scaled(src: &Path, name: &str, offsets: &[(&str, f64)], gains: &[(&str, f64)], keep_tare: bool) -> PathBuf {
    let dst = dir().join(format!("{name}.mcap"));
    let _ = std::fs::remove_file(&dst);
    let r = Recording::open(src).unwrap();
    let channels = r.channels();
    let mut w = RecordingWriter::create(&dst, &r.metadata, &r.attachments, &channels).unwrap();
    let cols: Vec<&[f64]> = channels.iter().map(|c| r.sensors.f64(c).unwrap()).collect();
    let add: Vec<f64> =
        channels.iter().map(|c| offsets.iter().find(|(n, _)| n == c).map_or(0.0, |(_, v)| *v)).collect();
    let mul: Vec<f64> = channels.iter().map(|c| gains.iter().find(|(n, _)| n == c).map_or(1.0, |(_, g)| *g)).collect();
    for (n, _) in offsets.iter().chain(gains) {
        assert!(channels.iter().any(|c| c == n), "{n} is recorded");
    }
    let mut events = r.events.iter().filter(|e| keep_tare || e.name != "tare").peekable();
    let (t, seq) = (r.sensors.t(), r.sensors.seq());
    for i in 0..r.sensors.len() {
        while let Some(e) = events.next_if(|e| e.t <= t[i]) {
            assert!(w.push_waiting(Message::Event(e.clone())));
        }
        let v: Vec<f64> = cols.iter().zip(&add).zip(&mul).map(|((c, a), g)| g * c[i] + a).collect();
        assert!(w.push_waiting(Message::Sensors(Sensors::new(seq[i], t[i], &v))));
    }
    for e in events {
        assert!(w.push_waiting(Message::Event(e.clone())));
    }
    w.finish().unwrap();
    dst
}

fn open(p: &Path) -> Dataset {
    Dataset::open(p, Some(&ufsc())).unwrap()
}

/// The truth of the virtual rig.
fn truth() -> model::Rig {
    config::virtual_rig::load(&root().join(VIRTUAL_RIG)).unwrap().truth.rig
}

/// Every rest channel's offset on a clean recording is zero within 4 standard errors,
/// and the standard errors are small (a well-measured zero, not a wide one).
fn clean_offsets_are_zero(ds: &Dataset, want: &[&str], se_max: f64) {
    assert!(ds.tare.phase.is_some(), "the daemon records a tare phase");
    let names: Vec<&str> = ds.tare.offsets.iter().map(|o| o.channel.as_str()).collect();
    assert_eq!(names, want);
    assert!(ds.tare.warnings.is_empty(), "{:?}", ds.tare.warnings);
    for o in &ds.tare.offsets {
        eprintln!("clean {}: offset {:+.3e} ± {:.3e} ({} samples)", o.channel, o.offset, o.se, o.samples);
        assert!(o.steady && o.applied, "{o:?}");
        assert!(o.se > 0.0 && o.se < se_max, "{o:?}");
        assert!(
            o.offset.abs() < 4.0 * o.se,
            "{}: {} ± {}: the bench is not at rest in the tare",
            o.channel,
            o.offset,
            o.se
        );
    }
}

/// The offsets identify measures on the rewritten recording are the ones added
/// (within 4 standard errors, and within 1e-6 of the clean recording's + the added,
/// since the noise is the same).
fn measures_the_added(clean: &Dataset, dirty: &Dataset, added: &[(&str, f64)]) {
    for (c, v) in added {
        let o = dirty.tare.offset(c).unwrap_or_else(|| panic!("{c} measured"));
        let o0 = clean.tare.offset(c).unwrap();
        eprintln!("{c}: added {v:+.4e}, measured {:+.4e} ± {:.2e}", o.offset, o.se);
        assert!(o.applied, "{o:?}");
        assert!((o.offset - v).abs() < 4.0 * o.se, "{c}: {} against {v}", o.offset);
        assert!((o.offset - o0.offset - v).abs() < 1e-6 * v.abs(), "{c}: {} − {} against {v}", o.offset, o0.offset);
    }
}

/// A recording of `experiment` and its copy with `added` offsets (tare kept), each
/// opened, after the checks above: `(clean path, clean, offset path, with offsets)`.
fn clean_and_offset(
    experiment: &Path,
    name: &str,
    rest: &[&str],
    added: &[(&str, f64)],
) -> (PathBuf, Dataset, PathBuf, Dataset) {
    let clean_path = record(experiment, name);
    let clean = open(&clean_path);
    clean_offsets_are_zero(&clean, rest, 0.01e5);
    let dirty_path = rewrite(&clean_path, &format!("{name}-offset"), added, true);
    let dirty = open(&dirty_path);
    measures_the_added(&clean, &dirty, added);
    (clean_path, clean, dirty_path, dirty)
}

fn rel(got: &Value, want: f64) -> f64 {
    (got.as_f64().unwrap() - want) / want
}

#[test]
fn pump_leakage_tare_removes_a_reservoir_offset_and_a_recording_without_tare_says_so() {
    let exp = root().join("experiments/pump-leakage.toml");
    let (clean_path, clean, dirty_path, dirty) = clean_and_offset(&exp, "leakage", &["p_T"], &[("p_T", 3.0e5)]);
    let t = truth();
    let j0 = identify::leakage::identify(&clean).unwrap().to_json();
    let j1 = identify::leakage::identify(&dirty).unwrap().to_json();
    for (i, pump) in t.pump.pumps.iter().enumerate() {
        let PumpLeakage::Laminar(k) = pump.leakage else { panic!("the truth's leakage is laminar") };
        let (p0, p1) = (&j0["pumps"][(i + 1).to_string()], &j1["pumps"][(i + 1).to_string()]);
        for (key, want, tol) in [("D", pump.displacement, 0.01), ("k_leak", k, 0.05)] {
            let (e0, e1) = (rel(&p0[key], want), rel(&p1[key], want));
            eprintln!("P{} {key}: clean {:+.3} %, with offsets removed {:+.3} %", i + 1, 100.0 * e0, 100.0 * e1);
            assert!(e1.abs() <= tol, "P{} {key} {:+.3} %", i + 1, 100.0 * e1);
            assert!((e1 - e0).abs() < 1e-3, "P{} {key}: {e1} against the clean {e0}", i + 1);
        }
    }

    // The binary reports the offsets, in text and JSON.
    let mut c = command("identify");
    c.args(["pump-leakage", "--json", "--rig"]).arg(ufsc()).arg(&dirty_path);
    let j = run_json(&mut c, "identify pump-leakage");
    let o = &j["tare"]["channels"]["p_T"];
    assert!((o["offset"].as_f64().unwrap() - 3.0e5).abs() < 4.0 * o["se"].as_f64().unwrap(), "{o}");
    assert_eq!(o["applied"], true);
    let out = command("identify").args(["pump-leakage", "--rig"]).arg(ufsc()).arg(&dirty_path).output().unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(
        text.contains("tare phase t = 0.000..1.000 s") && text.contains("p_T   +2.99") && text.contains("removed"),
        "{text}"
    );

    // An offset larger than 5 % of the 250 bar range: a warning naming the channel,
    // not removed.
    let wild = open(&rewrite(&clean_path, "leakage-wild", &[("p_T", 20e5)], true));
    let o = wild.tare.offset("p_T").unwrap();
    assert!(!o.applied, "{o:?}");
    assert!(
        wild.tare.warnings.iter().any(|w| w.contains("p_T") && w.contains("not removed")),
        "{:?}",
        wild.tare.warnings
    );
    let mean = |ds: &Dataset| ds.rec.sensors.f64("p_T").unwrap().iter().sum::<f64>() / ds.rec.sensors.len() as f64;
    let o0 = clean.tare.offset("p_T").unwrap().offset; // removed from the clean one
    assert!((mean(&wild) - mean(&clean) - 20e5 - o0).abs() < 1.0, "left as recorded");

    // Without a tare phase: the note, nothing changed, the fit as before.
    let old_path = rewrite(&clean_path, "leakage-no-tare", &[], false);
    let old = open(&old_path);
    assert_eq!((old.tare.phase, old.tare.offsets.len()), (None, 0));
    assert!(old.tare.text().contains(NO_TARE));
    let mut c = command("identify");
    c.args(["pump-leakage", "--json", "--rig"]).arg(ufsc()).arg(&old_path);
    let j = run_json(&mut c, "identify pump-leakage (no tare)");
    assert_eq!(j["tare"]["note"], NO_TARE);
    let uncorrected = Dataset::open_with(&clean_path, Some(&ufsc()), false).unwrap();
    let j3 = identify::leakage::identify(&uncorrected).unwrap().to_json();
    for p in ["1", "2", "3"] {
        for k in ["D", "k_leak"] {
            let (a, b) = (j["pumps"][p][k].as_f64().unwrap(), j3["pumps"][p][k].as_f64().unwrap());
            assert!((a / b - 1.0).abs() < 1e-9, "P{p} {k}: {a} against {b}: the fit of the recording as it is");
        }
    }
}

#[test]
fn flow_coefficient_tare_removes_port_and_flow_meter_offsets() {
    // Three valves (an LCU valve either way and a pump valve) keep the run short.
    let text = std::fs::read_to_string(root().join("experiments/flow-coefficient.toml")).unwrap();
    let valves = text.lines().find(|l| l.starts_with("valves")).unwrap();
    let exp = dir().join("flow-coefficient-3.toml");
    std::fs::write(&exp, text.replace(valves, "valves = [\"V_PA\", \"V_RB\", \"1V2\"]")).unwrap();
    let added = [("p_v1", 0.6e5), ("p_v2", -0.4e5), ("q_m", 0.2 / 60_000.0)];
    let (_, clean, dirty_path, dirty) = clean_and_offset(&exp, "flow", &["p_v1", "p_v2", "q_m"], &added);
    let t = truth();
    let j0 = identify::flow::identify(&clean).unwrap().to_json();
    let j1 = identify::flow::identify(&dirty).unwrap().to_json();
    let raw = Dataset::open_with(&dirty_path, Some(&ufsc()), false).unwrap();
    // Uncorrected, a 1 bar error on the smallest drops (0.2 bar) may leave no fit at all.
    let j2 = identify::flow::identify(&raw).ok().map(|r| r.to_json());
    let mut worst_uncorrected: f64 = 0.0;
    for v in [Valve::PA, Valve::RB, Valve::P2] {
        for (forward, key) in [(true, "k_v_12"), (false, "k_v_21")] {
            let want = t.valve(v).k_v(forward, t.fluid.density);
            let e = |j: &Value| rel(&j["valves"][v.name()][key], want);
            let (e0, e1) = (e(&j0), e(&j1));
            let e2 =
                j2.as_ref().and_then(|j| j["valves"][v.name()][key].as_f64()).map_or(f64::INFINITY, |k| k / want - 1.0);
            eprintln!(
                "{} {key}: clean {:+.3} %, offsets removed {:+.3} %, not removed {:+.3} %",
                v.name(),
                100.0 * e0,
                100.0 * e1,
                100.0 * e2
            );
            assert!(e1.abs() <= 0.02, "{} {key} {:+.3} %", v.name(), 100.0 * e1);
            assert!((e1 - e0).abs() < 1e-3, "{} {key}: {e1} against the clean {e0}", v.name());
            worst_uncorrected = worst_uncorrected.max(e2.abs());
        }
    }
    assert!(worst_uncorrected > 0.02, "the offsets matter: uncorrected, the worst k_v is off by {worst_uncorrected}");
}

/// The friction map's span phase: on the clean virtual bench every chamber
/// transmitter already reads its pair's pressure (factors 1 within the noise); with a
/// 2 % gain error put on p_B, the span scales p_B and p_D to read alike (the pair's
/// mean: p_B by 1.01/1.02, p_D by 1.01); with 15 % the factor is implausible and the
/// pair is left as it is, with a warning.
#[test]
fn friction_map_span_matches_the_gains_of_each_chamber_pair() {
    let clean_path = record(&root().join("experiments/friction-map.toml"), "friction-span");
    let clean = open(&clean_path);
    assert!(clean.tare.span_phase.is_some(), "the archived friction map has a span phase");
    let names: Vec<&str> = clean.tare.gains.iter().map(|g| g.channel.as_str()).collect();
    assert_eq!(names, ["p_A", "p_C", "p_B", "p_D"]);
    for g in &clean.tare.gains {
        eprintln!("clean {}: level {:.4e} ± {:.1e} Pa, factor {:.6}", g.channel, g.level, g.se, g.factor);
        assert!(g.applied && g.level > 10e5, "{g:?}");
        assert!((g.factor - 1.0).abs() < 4.0 * g.se / g.level, "{g:?}: a gain error on a clean bench");
    }
    let scaled = open(&rewrite_scaled(&clean_path, "friction-span-2pc", &[], &[("p_B", 1.02)], true));
    let factor = |ds: &Dataset, c: &str| ds.tare.gains.iter().find(|g| g.channel == c).unwrap().factor;
    let (f_b, f_d) = (factor(&scaled, "p_B"), factor(&scaled, "p_D"));
    eprintln!("p_B x1.02: factors p_B {f_b:.6}, p_D {f_d:.6}");
    assert!((f_b * 1.02 - f_d).abs() < 2e-4, "p_B and p_D read alike after the span: {f_b} {f_d}");
    assert!((f_d - 1.01).abs() < 2e-4 && (f_b - 1.01 / 1.02).abs() < 2e-4, "{f_b} {f_d}");
    for c in ["p_A", "p_C"] {
        assert!((factor(&scaled, c) - factor(&clean, c)).abs() < 1e-9, "{c}: the other pair is untouched");
    }
    // The recording as identify fits it: p_B scaled back, p_D up, the clean bench × 1.01.
    let mean_ratio = |c: &str| {
        let (a, b) = (scaled.rec.sensors.f64(c).unwrap(), clean.rec.sensors.f64(c).unwrap());
        let big: Vec<usize> = (0..a.len()).filter(|&i| b[i].abs() > 5e5).collect();
        big.iter().map(|&i| a[i] / b[i]).sum::<f64>() / big.len() as f64
    };
    for c in ["p_B", "p_D"] {
        let r = mean_ratio(c);
        eprintln!("{c}: fitted samples / clean ones {r:.6}");
        assert!((r - 1.01).abs() < 3e-4, "{c}: {r}");
    }
    let wild = open(&rewrite_scaled(&clean_path, "friction-span-15pc", &[], &[("p_B", 1.15)], true));
    assert!(wild.tare.gains.iter().filter(|g| g.group == 1).all(|g| !g.applied), "{:?}", wild.tare.gains);
    assert!(
        wild.tare.warnings.iter().any(|w| w.contains("p_B") && w.contains("not matched")),
        "{:?}",
        wild.tare.warnings
    );
    assert!(wild.tare.gains.iter().filter(|g| g.group == 0).all(|g| g.applied), "the other pair still matched");
}
