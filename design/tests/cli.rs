//! The `design` binary as a designer runs it: the case study, pumps for the bench
//! cylinder, the sweep, the rig file it writes, and its errors.

use assert_cmd::Command;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn case() -> PathBuf {
    root().join("design/examples/case-study.toml")
}

fn design() -> Command {
    let mut c = Command::cargo_bin("design").unwrap();
    c.current_dir(root());
    c
}

fn json_of(args: &[&str]) -> (Value, String) {
    let out = design().args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{stderr}");
    (serde_json::from_slice(&out.stdout).expect("one JSON object on stdout"), stderr)
}

/// "e_t = 228.728 mm/s" after `label` in the text report.
fn mm_s_after(text: &str, label: &str) -> f64 {
    let line = text.lines().find(|l| l.starts_with(label)).unwrap_or_else(|| panic!("no {label} in {text}"));
    let i = line.find("e_t = ").unwrap() + 6;
    line[i..].split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn case_study_beats_the_local_baseline_and_meets_every_constraint() {
    let c = case();
    let (j, text) = json_of(&["size", c.to_str().unwrap(), "--json"]);
    let keys: Vec<&str> = j.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(keys, ["areas", "displacements", "e_t", "max_error", "mean_resolution", "velocities"]);
    let a = |k: &str| j["areas"][k].as_f64().unwrap();
    let d = |k: &str| j["displacements"][k].as_f64().unwrap();
    let (a_a, a_b, a_c, a_d) = (a("A_A"), a("A_B"), a("A_C"), a("A_D"));
    // MODEL.md §9: A_B = A_e = 12.86 cm², A_C = A_B/1.2, A_A = A_D + A_C·(α² − 1)/(α + 1).
    assert!((a_b - 12.863e-4).abs() < 1e-7);
    assert!((a_c - a_b / 1.2).abs() < 1e-7);
    assert!((a_a - a_d - a_c * 0.44 / 2.2).abs() < 2e-7);
    for x in [a_a, a_b, a_c, a_d] {
        assert!((1e-4..=100e-4).contains(&x));
    }
    assert!(a_a + a_c >= a_d && a_a + a_c >= a_b && a_b + a_d >= a_a && a_b + a_d >= a_c);
    let (d1, d2, d3) = (d("D_1"), d("D_2"), d("D_3"));
    assert!(0.1e-6 <= d1 && d1 <= d2 && d2 <= d3 && d3 <= 30e-6);
    let v: Vec<f64> = j["velocities"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert_eq!(v.len(), 43);
    assert!(v.windows(2).all(|w| w[0] <= w[1]));
    // e_t is Σ|v_r − v_d| against the linear target.
    let e_t: f64 = v.iter().enumerate().map(|(i, x)| (x - (-0.111 + 0.222 * i as f64 / 42.0)).abs()).sum();
    assert!((e_t - j["e_t"].as_f64().unwrap()).abs() < 1e-9);
    // Better than (or equal to) the source's single local start, reported in the same run.
    let base = mm_s_after(&text, "baseline");
    assert!(j["e_t"].as_f64().unwrap() * 1e3 <= base + 1e-9, "{text}");
    assert!(text.contains("constraints: all hold"), "{text}");
}

#[test]
fn ten_seeds_agree_within_one_percent() {
    let c = case();
    let e: Vec<f64> = (1..=10)
        .map(|s| json_of(&["size", c.to_str().unwrap(), "--json", "--seed", &s.to_string()]).0["e_t"].as_f64().unwrap())
        .collect();
    let (lo, hi) = e.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
    assert!(hi / lo - 1.0 < 0.01, "{e:?}");
}

#[test]
fn pumps_for_the_bench_cylinder_beat_the_prototype_pumps() {
    let rig = root().join("rigs/ufsc-deha.toml");
    let (j, text) = json_of(&["pumps", "--rig", rig.to_str().unwrap(), "--speed", "600rpm", "--json"]);
    assert_eq!(j["areas"]["A_A"].as_f64().unwrap(), 15.44e-4);
    let proto = mm_s_after(&text, "the rig's own pumps");
    assert!(j["e_t"].as_f64().unwrap() * 1e3 < proto, "{text}");
    assert!(text.contains("D = 2.500/4.000/6.000 cm³/rev"), "{text}");
}

#[test]
fn sweep_is_monotone_in_load() {
    let c = case();
    let (j, _) = json_of(&["sweep", c.to_str().unwrap(), "--load", "5kN:40kN:5kN", "--json"]);
    let rows = j["sweep"].as_array().unwrap();
    assert_eq!(rows.len(), 8);
    for w in rows.windows(2) {
        let f = |r: &Value, k: &str| r[k].as_f64().unwrap();
        assert!(f(&w[1], "F_L") > f(&w[0], "F_L"));
        assert!(f(&w[1], "A_e") > f(&w[0], "A_e"));
        assert!(f(&w[1], "total_displacement") > f(&w[0], "total_displacement"), "{w:?}");
    }
}

#[test]
fn written_rig_lists_exactly_the_promised_velocities() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("case.toml");
    let plots = dir.path().join("plots");
    let c = case();
    let (j, text) = json_of(&[
        "size",
        c.to_str().unwrap(),
        "--json",
        "--write-rig",
        out.to_str().unwrap(),
        "--plot",
        plots.to_str().unwrap(),
    ]);
    assert!(text.contains("cylinder.A_A: \"15.44 cm^2\" -> \"12.863 cm^2\""), "{text}");
    let rf = config::rigfile::load(&out).expect("daq rig check accepts it");
    let set = model::velocity_set::VelocitySet::from_rig(&rf.rig);
    // serde_json's default float parser is not correctly rounded: read the printed
    // (shortest round-trip) numbers with Rust's own parser, as Python's json would.
    let _ = &j;
    let out_json = design().args(["size", c.to_str().unwrap(), "--json"]).output().unwrap().stdout;
    let raw = String::from_utf8(out_json).unwrap();
    let list = raw.split("\"velocities\":[").nth(1).unwrap().split(']').next().unwrap();
    let promised: Vec<f64> = list.split(',').map(|x| x.parse().unwrap()).collect();
    let listed: Vec<f64> = set.entries.iter().map(|e| e.velocity).collect();
    assert_eq!(listed, promised);
    let written = std::fs::read_to_string(&out).unwrap();
    assert!(written.contains("# LuGre") || written.contains("# v > 0"), "template comments kept");
    for f in ["velocities.png", "error.png", "resolution.png", "pressure.png"] {
        let b = std::fs::read(plots.join(f)).unwrap();
        assert!(b.starts_with(b"\x89PNG") && b.len() > 10_000, "{f}");
    }
}

#[test]
fn impossible_requirements_name_the_requirement() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(case()).unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, text.replace("p_W = \"20 MPa\"", "p_W = \"0.5 MPa\"")).unwrap();
    let out = design().args(["size", bad.to_str().unwrap()]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("bad.toml:14: key requirements.p_W: expected a working pressure above the tank pressure"),
        "{e}"
    );
    assert!(out.stdout.is_empty());
    std::fs::write(&bad, text.replace("t_s = \"1 s\"", "t_s = \"2 ms\"").replace("\"40000 N*s/m\"", "0")).unwrap();
    let out = design().args(["size", bad.to_str().unwrap(), "--json"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("key requirements.t_s") && e.contains("maximum velocity"), "{e}");
    let out = design().args(["sweep", case().to_str().unwrap(), "--load", "5kN:40bar:5kN"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--load"));
}
