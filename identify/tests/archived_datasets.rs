//! The tools on the archived recordings the daemon generated on the virtual rig
//! (`datasets/`, `datasets/MANIFEST.toml`): the recovered parameters against the truth
//! the daemon simulated (`rigs/virtual/ufsc-deha.toml`, read here by the test, never
//! by the tool), within the tolerances of issue 5.

use assert_cmd::Command;
use model::Valve;
use serde_json::Value;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn identify(kind: &str, file: &str) -> Value {
    let o = Command::new(env!("CARGO_BIN_EXE_identify"))
        .arg(kind)
        .arg(root().join("datasets").join(file))
        .arg("--rig")
        .arg(root().join("rigs/ufsc-deha.toml"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(o.status.success(), "{kind}: {}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn truth() -> model::Rig {
    config::virtual_rig::load(&root().join("rigs/virtual/ufsc-deha.toml")).unwrap().truth.rig
}

fn within(name: &str, got: f64, want: f64, rel: f64) {
    let e = (got - want).abs() / want.abs();
    println!("{name}: {got:.6e} vs truth {want:.6e} ({:+.2} %)", 100.0 * (got - want) / want);
    assert!(e <= rel, "{name}: {got} vs truth {want}: {:.2} % > {:.1} %", 100.0 * e, 100.0 * rel);
}

#[test]
fn friction_from_the_daemons_friction_map() {
    let j = identify("friction", "friction.mcap");
    let t = truth();
    for (dir, set) in [("positive", t.friction.positive), ("negative", t.friction.negative)] {
        let p = &j[dir];
        within(&format!("{dir} F_S"), p["F_S"].as_f64().unwrap(), set.f_s, 0.03);
        within(&format!("{dir} F_C"), p["F_C"].as_f64().unwrap(), set.f_c, 0.03);
        within(&format!("{dir} sigma2"), p["sigma2"].as_f64().unwrap(), set.sigma2, 0.05);
        within(&format!("{dir} v_s"), p["v_s"].as_f64().unwrap(), set.v_s, 0.10);
        // The map searched the breakaway force itself before its windows.
        let b = &j["breakaway"][dir];
        within(&format!("{dir} breakaway (daq)"), b["F_daq"].as_f64().unwrap(), set.f_s, 0.02);
        within(&format!("{dir} breakaway (F_h peak)"), b["F"].as_f64().unwrap(), set.f_s, 0.02);
    }
}

#[test]
fn flow_coefficients_from_the_daemons_flow_bench() {
    let j = identify("flow-coefficient", "flow-coefficient.mcap");
    let t = truth();
    for v in Valve::ALL {
        let p = &j["valves"][v.name()];
        for (fwd, key) in [(true, "k_v_12"), (false, "k_v_21")] {
            let want = t.valve(v).k_v(fwd, t.fluid.density);
            within(&format!("{} {key}", v.name()), p[key].as_f64().unwrap(), want, 0.02);
        }
    }
}

#[test]
fn pump_displacement_and_leakage_from_the_daemons_leakage_bench() {
    let j = identify("pump-leakage", "pump-leakage.mcap");
    let t = truth();
    for (i, pump) in t.pump.pumps.iter().enumerate() {
        let p = &j["pumps"][(i + 1).to_string()];
        within(&format!("P{} D", i + 1), p["D"].as_f64().unwrap(), pump.displacement, 0.01);
        let model::rig::PumpLeakage::Laminar(k) = pump.leakage else { panic!("the truth's leakage is laminar") };
        within(&format!("P{} k", i + 1), p["k_leak"].as_f64().unwrap(), k, 0.05);
    }
}
