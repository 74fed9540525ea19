//! `[imperfections]` and the sensor errors of the virtual rig "truth C"
//! (`rigs/virtual/mismatch-deha.toml`): read by `virtual_rig::load`, rejected by the
//! rig-file reader, every bad value an error naming the file, line and key.

use config::virtual_rig;
use config::{rigfile, FileError};
use model::Valve;
use std::path::{Path, PathBuf};

fn repo(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
}

const TRUTH_C: &str = "rigs/virtual/mismatch-deha.toml";

#[test]
fn truth_c_loads_with_its_imperfections_and_sensor_errors() {
    let vr = virtual_rig::load(&repo(TRUTH_C)).unwrap();
    let imp = &vr.imperfections;
    let air = imp.entrained_air.unwrap();
    assert!((air.fraction - 0.005).abs() < 1e-15);
    assert_eq!(air.polytropic_exponent, 1.4);
    assert!((air.atmospheric_pressure - 101_325.0).abs() < 1e-6);
    let r = imp.pump_ripple.as_ref().unwrap();
    assert_eq!((r.amplitude, r.teeth, r.phases.clone()), (0.04, 11, vec![0.0, 2.1, 4.2]));
    let d = imp.friction_drift.unwrap();
    assert_eq!((d.f_c, d.f_s, d.sigma2, d.tau), (-0.06, -0.06, -0.25, 150.0));
    assert!((imp.valve_hysteresis[Valve::PA.index()] - 0.04e-3).abs() < 1e-15);
    assert!((imp.valve_hysteresis[Valve::RD.index()] - 0.08e-3).abs() < 1e-15);
    assert!((imp.valve_hysteresis[Valve::P2.index()] - 0.05e-3).abs() < 1e-15);
    assert_eq!(imp.valve_hysteresis[Valve::RA.index()], 0.0);
    let f = &vr.truth.rig.friction;
    assert_eq!((f.positive.f_s, f.negative.f_s), (740.0, 720.0));
    assert_eq!((f.positive.sigma0, f.positive.sigma1, f.negative.sigma1), (3e6, 2000.0, 2000.0));
    let s = |n: &str| vr.sensor(n).unwrap();
    assert!((s("p_A").offset - 0.35e5).abs() < 1e-9 && s("p_A").gain == 1.0);
    assert!((s("p_C").offset + 0.25e5).abs() < 1e-9);
    assert_eq!(s("p_B").gain, 1.012);
    assert!((s("x").offset - 1e-4).abs() < 1e-15);
    assert!((s("F_L").offset - 60.0).abs() < 1e-12);
    assert_eq!(s("q_m").gain, 1.02);
    // The other truths have none.
    for other in ["rigs/virtual/ufsc-deha.toml", "rigs/virtual/rebuilt-deha.toml"] {
        let vr = virtual_rig::load(&repo(other)).unwrap();
        assert!(vr.imperfections.is_none(), "{other}");
        assert!(vr.sensors.iter().all(|m| m.offset == 0.0 && m.gain == 1.0), "{other}");
    }
}

#[test]
fn the_rig_file_reader_rejects_imperfections_with_file_line_and_key() {
    let path = repo(TRUTH_C);
    let e = rigfile::load(&path).unwrap_err();
    let text = std::fs::read_to_string(&path).unwrap();
    let line = text.lines().position(|l| l.starts_with("[imperfections")).unwrap() + 1;
    let loc = e.location().unwrap();
    assert_eq!((loc.line, loc.key.as_str()), (line, "imperfections"), "{e}");
    let msg = e.to_string();
    assert!(msg.starts_with(&format!("{}:{line}: key imperfections", path.display())), "{msg}");
    assert!(msg.contains("--virtual-rig"), "{msg}");
}

/// A copy of truth C (and its sensor file) with one replacement, in `dir`.
fn variant(dir: &Path, truth: Edit<'_>, sensors: Edit<'_>) -> PathBuf {
    let mut t = std::fs::read_to_string(repo(TRUTH_C)).unwrap();
    let mut s = std::fs::read_to_string(repo("rigs/virtual/mismatch-deha.sensors.toml")).unwrap();
    if let Some((a, b)) = truth {
        assert!(t.contains(a), "{a}");
        t = t.replacen(a, b, 1);
    }
    if let Some((a, b)) = sensors {
        assert!(s.contains(a), "{a}");
        s = s.replacen(a, b, 1);
    }
    let p = dir.join("v.toml");
    std::fs::write(&p, t).unwrap();
    std::fs::write(dir.join("v.sensors.toml"), s).unwrap();
    p
}

/// A replacement `(from, to)` in one of the two files.
type Edit<'a> = Option<(&'a str, &'a str)>;

fn key_of(e: &FileError) -> String {
    e.location().unwrap().key.clone()
}

#[test]
fn bad_imperfections_and_sensor_errors_name_their_key() {
    let dir = tempfile::tempdir().unwrap();
    let cases: [(Edit<'_>, Edit<'_>, &str); 9] = [
        (Some(("V_RD = \"0.08 mm\"", "V_RD = \"0.5 mm\"")), None, "imperfections.valve_hysteresis.V_RD"),
        (Some(("V_RD = \"0.08 mm\"", "V_XX = \"0.08 mm\"")), None, "imperfections.valve_hysteresis.V_XX"),
        (
            Some(("free_air_fraction = \"0.5 %\"", "free_air_fraction = \"60 %\"")),
            None,
            "imperfections.entrained_air.free_air_fraction",
        ),
        (
            Some(("polytropic_exponent = 1.4", "polytropic_exponent = 1.7")),
            None,
            "imperfections.entrained_air.polytropic_exponent",
        ),
        (Some(("teeth = 11", "teeth = 11.5")), None, "imperfections.pump_ripple.teeth"),
        (Some(("phases = [0.0, 2.1, 4.2]", "phases = [0.0, 2.1, 4.2, 1.0]")), None, "imperfections.pump_ripple.phases"),
        (Some(("tau = \"150 s\"", "tau = \"150 bar\"")), None, "imperfections.friction_drift.tau"),
        (None, Some(("offset = \"0.35 bar\"", "offset = \"0.35 mm\"")), "sensors.p_A.offset"),
        (None, Some(("gain = 1.012", "gain = 3")), "sensors.p_B.gain"),
    ];
    for (truth, sensors, key) in cases {
        let p = variant(dir.path(), truth, sensors);
        let e = virtual_rig::load(&p).expect_err(key);
        assert_eq!(key_of(&e), key, "{e}");
        assert!(e.to_string().contains("v.") && e.location().unwrap().line > 0, "{e}");
    }
}
