//! End-to-end: every experiment kind on the virtual rig (`--speed max`, short
//! sequences), and what its recording must hold: every topic, contiguous `seq`, the
//! exact sample count, phase windows paired and labelled as FORMAT.md says, and the
//! physics the sequence sets up (the rod moves the way the window says, flows and
//! pressures follow their setpoints).

mod common;

use common::{daq, ufsc};
use recording::{Event, EventKind, Recording};
use std::path::{Path, PathBuf};

/// Runs experiment text `exp` into `dir/name.mcap`; returns the file and stderr.
fn run(dir: &Path, name: &str, exp: &str) -> (PathBuf, String) {
    let e = dir.join(format!("{name}.toml"));
    std::fs::write(&e, exp).unwrap();
    let out = dir.join(format!("{name}.mcap"));
    let o = daq()
        .args(["run", "--rig"])
        .arg(ufsc())
        .arg("--experiment")
        .arg(&e)
        .arg("--out")
        .arg(&out)
        .args(["--speed", "max", "--seed", "5"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr).to_string();
    assert!(o.status.success(), "{name}: {stderr}");
    (out, stderr)
}

/// Checks the container-level invariants and returns the recording.
fn check_common(out: &Path, with_controller: bool) -> Recording {
    let rec = Recording::open(out).unwrap();
    assert!(rec.complete);
    let n = rec.sensors.len();
    assert!(n > 100);
    let mut tables = vec![&rec.sensors, &rec.command, &rec.setpoint];
    if with_controller {
        tables.push(&rec.controller);
    }
    for t in tables {
        assert_eq!(t.len(), n, "{}", t.topic());
        assert!(t.seq().iter().enumerate().all(|(i, &s)| s == i as u64), "{}: seq not contiguous", t.topic());
    }
    let end = rec.events.iter().find(|e| e.kind == EventKind::RunEnd).expect("run_end");
    assert_eq!(end.data["samples"].as_u64(), Some(n as u64), "run_end counts every sample");
    assert!(!rec.events.iter().any(|e| e.kind == EventKind::Trip), "{:?}", rec.events);
    assert_eq!(rec.health.len(), n / 1000);
    rec
}

/// The phase windows: (start event, end event), checked to pair up in order.
fn windows(rec: &Recording) -> Vec<(Event, Event)> {
    let mut out = Vec::new();
    let mut open: Option<Event> = None;
    for e in &rec.events {
        match e.kind {
            EventKind::PhaseStart => {
                assert!(open.is_none(), "nested phase at t = {}", e.t);
                open = Some(e.clone());
            }
            EventKind::PhaseEnd => {
                let s = open.take().expect("phase_end without phase_start");
                assert_eq!(s.data, e.data, "start and end describe the same window");
                assert!(e.t > s.t);
                out.push((s, e.clone()));
            }
            _ => {}
        }
    }
    assert!(open.is_none(), "a window was left open");
    // The identification sequences start with their tare phase; the windows follow.
    if let Some(i) = out.iter().position(|(s, _)| s.name == "tare") {
        assert_eq!(i, 0, "the tare phase comes first");
        out.remove(0);
    }
    out
}

/// Samples of column `name` with `t` in [a, b).
fn slice(rec: &Recording, name: &str, a: f64, b: f64) -> Vec<f64> {
    let t = rec.sensors.t();
    let v = rec.sensors.require(name).unwrap();
    t.iter().zip(v).filter(|(&t, _)| t >= a && t < b).map(|(_, &v)| v).collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn velocity_open_loop_holds_each_entry_and_moves_its_way() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "velocity-open-loop"
name = "vol-short"
indices = [0, 42, 30]
hold = "0.6 s"
travel = ["40 mm", "160 mm"]
"#;
    let (out, _) = run(dir.path(), "vol", exp);
    let rec = check_common(&out, true);
    let w = windows(&rec);
    assert_eq!(w.len(), 3);
    let idx = rec.setpoint.require("index").unwrap();
    for (s, e) in &w {
        assert_eq!(s.data["experiment"], "velocity-open-loop");
        let v_nom = s.data["v_nominal"].as_f64().unwrap();
        let i = s.data["index"].as_u64().unwrap() as f64;
        let k = (s.t * 1000.0).round() as usize;
        assert_eq!(idx[k + 1], i, "the setpoint names the entry held");
        // The rod moves in the entry's direction at about its velocity (second half
        // of the window, friction and leakage make it somewhat slower).
        let mid = 0.5 * (s.t + e.t);
        let x = slice(&rec, "x", mid, e.t);
        let v = (x[x.len() - 1] - x[0]) / ((x.len() - 1) as f64 * 1e-3);
        assert!(v * v_nom > 0.0 && (v / v_nom) > 0.6 && (v / v_nom) < 1.1, "entry {i}: {v} m/s vs {v_nom}");
    }
}

#[test]
fn friction_map_windows_move_the_rod_in_their_direction() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "friction-map"
name = "friction-short"
p_AC = "20 bar"
drive = ["900 N", "1400 N"]
hold = "0.8 s"
travel = ["40 mm", "160 mm"]
"#;
    let (out, _) = run(dir.path(), "fm", exp);
    let rec = check_common(&out, false);
    let w = windows(&rec);
    assert_eq!(w.len(), 4);
    assert!(rec.sensors.f64("p_1").is_none(), "the friction bench has no pump");
    let mut speeds = Vec::new();
    for (s, e) in &w {
        assert_eq!(s.data["experiment"], "friction");
        let dir = if s.data["direction"] == "+" { 1.0 } else { -1.0 };
        let x = slice(&rec, "x", s.t + 0.3, e.t);
        let v = (x[x.len() - 1] - x[0]) / ((x.len() - 1) as f64 * 1e-3);
        assert!(v * dir > 1e-3, "window {:?}: v = {v}", s.data);
        // The setpoint is what the window says.
        let k = (s.t * 1000.0).round() as usize + 1;
        let p_bd = rec.setpoint.require("p_BD_set").unwrap()[k];
        assert!((p_bd - s.data["p_BD"].as_f64().unwrap()).abs() < 1.0);
        speeds.push(v.abs());
    }
    // The directions alternate, each direction's forces rising.
    assert_eq!(w.iter().map(|(s, _)| s.data["direction"].as_str().unwrap()).collect::<Vec<_>>(), ["+", "-", "+", "-"]);
    assert!(speeds[2] > speeds[0] && speeds[3] > speeds[1], "more force, faster: {speeds:?}");
}

#[test]
fn friction_map_searches_the_breakaway_then_places_its_windows_above_it() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "friction-map"
name = "friction-search"
p_AC = "20 bar"
breakaway_ramp = "200 N/s"
breakaway_from = "500 N"
max_velocity = "0.03 m/s"
hold = "0.6 s"
travel = ["40 mm", "160 mm"]
return_drive = "2000 N"
"#;
    let (out, _) = run(dir.path(), "fs", exp);
    let rec = check_common(&out, false);
    let phases = rec.phases();
    let searches: Vec<_> = phases.iter().filter(|p| p.experiment() == Some("friction-breakaway")).collect();
    assert_eq!(searches.len(), 2, "one breakaway search per direction");
    let mut found = Vec::new();
    for s in &searches {
        let end = rec
            .events
            .iter()
            .find(|e| e.kind == recording::EventKind::PhaseEnd && e.name == s.name && Some(e.t) == s.t_end)
            .unwrap();
        let f_b = end.data["F_breakaway"].as_f64().expect("the search found the breakaway");
        // The documented UFSC bench breaks away at about 800 N forward, 760 N backward.
        assert!((700.0..900.0).contains(&f_b), "{}: F_breakaway {f_b}", s.data["direction"]);
        found.push((s.data["direction"].as_str().unwrap().to_string(), s.t_start, f_b));
    }
    assert_eq!((found[0].0.as_str(), found[1].0.as_str()), ("+", "-"));
    let w: Vec<_> = phases.iter().filter(|p| p.experiment() == Some("friction")).collect();
    assert!(w.len() >= 4, "windows placed above the breakaway force: {}", w.len());
    for s in &w {
        let d = s.data["direction"].as_str().unwrap();
        let (_, t_search, f_b) = found.iter().find(|f| f.0 == d).unwrap();
        assert!(s.t_start > *t_search, "a direction's search comes before its windows");
        // |F_h| of the window from its p_BD: just above the breakaway force or more.
        let a = (15.44e-4 + 7.07e-4, 11.02e-4 + 13.44e-4);
        let f = (20e5 * a.0 - s.data["p_BD"].as_f64().unwrap() * a.1).abs();
        assert!(f >= 1.004 * f_b, "window {d} at {f} N, breakaway {f_b} N");
    }
    // The windows alternate directions while both have some. Each direction starts
    // with its reference window and runs it again (`repeat`) after every 4 of its map
    // windows and at the end, always at one force; the repeat windows proper come
    // last, at the forces of earlier windows of their direction, its last (fastest)
    // window among them.
    let is = |p: &&recording::Phase, k: &str| p.data.get(k) == Some(&serde_json::Value::Bool(true));
    let dirs: Vec<&str> = w.iter().map(|p| p.data["direction"].as_str().unwrap()).collect();
    // Up to the first direction's last map window.
    let done = ["+", "-"]
        .iter()
        .map(|d| w.iter().rposition(|p| p.data["direction"] == *d && !is(p, "repeat") && !is(p, "reference")).unwrap())
        .min()
        .unwrap();
    assert!(done >= 3 && (0..done).all(|i| dirs[i] != dirs[i + 1]), "the directions alternate: {dirs:?}");
    let first_repeat = w.iter().position(|p| is(p, "repeat") && !is(p, "reference")).expect("repeat windows");
    assert!(w[first_repeat..].iter().all(|p| is(p, "repeat")), "repeat windows come last");
    for d in ["+", "-"] {
        let mine: Vec<_> = w.iter().filter(|p| p.data["direction"] == d).collect();
        assert!(is(mine[0], "reference") && !is(mine[0], "repeat"), "{d}: the reference window first");
        let refs: Vec<_> = mine.iter().filter(|p| is(p, "reference")).collect();
        let map: Vec<_> = mine.iter().filter(|p| !is(p, "reference") && !is(p, "repeat")).collect();
        assert!(refs.len() >= 2 && refs.iter().all(|p| p.data["p_BD"] == refs[0].data["p_BD"]), "{d}: {refs:?}");
        // Before map windows 0, 4, 8, ... and once at the end.
        assert_eq!(refs.len(), 2 + (map.len() - 1) / 4, "{d}: {} map windows, {refs:?}", map.len());
        let again: Vec<_> = mine.iter().filter(|p| is(p, "repeat") && !is(p, "reference")).collect();
        for r in &again {
            assert!(
                map.iter().any(|p| p.data["p_BD"] == r.data["p_BD"] && p.data["p_AC"] == r.data["p_AC"]),
                "{d}: {r:?}"
            );
        }
        let last = map.last().unwrap();
        assert!(again.iter().any(|r| r.data["p_BD"] == last.data["p_BD"]), "{d}: the fastest window is repeated");
    }
}

#[test]
fn flow_coefficient_windows_hold_the_set_flow_and_a_pressure_drop() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "flow-coefficient"
name = "flow-short"
valves = ["V_PA", "1V2"]
directions = ["12", "21"]
flows = ["5 L/min", "10 L/min"]
hold = "0.4 s"
"#;
    let (out, _) = run(dir.path(), "fc", exp);
    let rec = check_common(&out, false);
    let w = windows(&rec);
    assert_eq!(w.len(), 8);
    let mut drops = Vec::new();
    for (s, e) in &w {
        assert_eq!(s.data["experiment"], "flow-coefficient");
        let q_set = s.data["q_set"].as_f64().unwrap();
        let q = mean(&slice(&rec, "q_m", e.t - 0.1, e.t));
        assert!((q - q_set).abs() < 0.03 * q_set, "flow meter {q} vs set {q_set}");
        let (p1, p2) = (mean(&slice(&rec, "p_v1", e.t - 0.1, e.t)), mean(&slice(&rec, "p_v2", e.t - 0.1, e.t)));
        let dp = if s.data["direction"] == "12" { p1 - p2 } else { p2 - p1 };
        assert!(dp > 0.2e5, "{:?}: upstream is the higher pressure, dp = {dp}", s.data);
        drops.push(dp);
    }
    // Doubling the flow about quadruples the drop (turbulent orifice).
    let r = drops[1] / drops[0];
    assert!(r > 3.0 && r < 5.0, "{drops:?}");
}

#[test]
fn valve_timing_window_holds_every_edge_and_the_pressure_switches() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "valve-timing"
name = "timing-short"
valves = ["V_RB", "1V3"]
cycles = 2
"#;
    let (out, _) = run(dir.path(), "vt", exp);
    let rec = check_common(&out, false);
    let w = windows(&rec);
    assert_eq!(w.len(), 2);
    for ((s, e), name) in w.iter().zip(["V_RB", "1V3"]) {
        assert_eq!(s.data["valve"], name);
        assert_eq!(s.data["pressure"], "p_v1");
        let t = rec.command.t();
        let c = rec.command.require(name).unwrap();
        let edges = t.iter().zip(c.windows(2)).filter(|(&t, w)| t > s.t && t < e.t && w[0] != w[1]).count();
        assert_eq!(edges, 4, "{name}: two cycles = four edges");
        let p = slice(&rec, "p_v1", s.t, e.t);
        let (lo, hi) = p.iter().fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo > 20e5, "{name}: pressure swing {lo}..{hi}");
    }
}

#[test]
fn pump_leakage_windows_deliver_less_at_higher_pressure() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "pump-leakage"
name = "leak-short"
pumps = [1, 3]
pressures = ["20 bar", "90 bar"]
hold = "0.5 s"
rest = "0.3 s"
"#;
    let (out, _) = run(dir.path(), "pl", exp);
    let rec = check_common(&out, false);
    let w = windows(&rec);
    assert_eq!(w.len(), 4);
    let mut q = Vec::new();
    for (s, e) in &w {
        assert_eq!(s.data["experiment"], "pump-leakage");
        let pump = s.data["pump"].as_u64().unwrap();
        let p = mean(&slice(&rec, &format!("p_{pump}"), e.t - 0.2, e.t));
        let p_set = s.data["p_set"].as_f64().unwrap();
        assert!(p > p_set && p < p_set + 5e5, "pump {pump}: {p} Pa at setting {p_set}");
        let d = s.data["D_nominal"].as_f64().unwrap() * s.data["speed"].as_f64().unwrap();
        let qm = mean(&slice(&rec, "q_m", e.t - 0.2, e.t));
        assert!(qm < d && qm > 0.7 * d, "pump {pump}: {qm} of {d}");
        q.push(qm);
    }
    assert!(q[1] < q[0] && q[3] < q[2], "leakage grows with pressure: {q:?}");
}

#[test]
fn unknown_valve_in_an_experiment_is_bad_input_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let e = dir.path().join("bad.toml");
    std::fs::write(&e, "kind = \"valve-timing\"\nname = \"x\"\nvalves = [\"V_PA\", \"V_QQ\"]\n").unwrap();
    let o = daq()
        .args(["run", "--rig"])
        .arg(ufsc())
        .arg("--experiment")
        .arg(&e)
        .arg("--out")
        .arg(dir.path().join("x.mcap"))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.toml:3") && err.contains("valves[1]") && err.contains("V_QQ"), "{err}");
}

/// The presliding sweep (`presliding`): after the last window, a phase of the
/// set length whose force amplitude is `presliding_force` of the smaller breakaway
/// force found, B and D swinging by it around their rest pressure and A and C held;
/// the rod stays at rest (it moves by far less than the breakaway threshold) and
/// oscillates.
#[test]
fn friction_map_presliding_sweep_swings_the_force_below_the_breakaway() {
    let dir = tempfile::tempdir().unwrap();
    let exp = r#"
kind = "friction-map"
name = "friction-presliding"
back_pressure = "5 bar"
breakaway_ramp = "200 N/s"
breakaway_from = "300 N"
max_velocity = "0.03 m/s"
hold = "0.6 s"
travel = ["40 mm", "160 mm"]
return_drive = "2000 N"
presliding = "2 s"
presliding_force = 0.25
presliding_band = ["10 Hz", "100 Hz"]
"#;
    let (out, _) = run(dir.path(), "fp", exp);
    let rec = check_common(&out, false);
    let phases = rec.phases();
    let kinds: Vec<&str> = phases.iter().filter_map(|p| p.experiment()).collect();
    let at = kinds.iter().position(|&k| k == "friction-presliding").expect("a presliding phase");
    assert_eq!(&kinds[..3], ["tare", "friction-breakaway", "friction-breakaway"], "the searches first");
    assert!(kinds[3..at].len() >= 4 && kinds[3..at].iter().all(|&k| k == "friction"), "then the windows: {kinds:?}");
    assert_eq!(at, kinds.len() - 1, "the sweep last: {kinds:?}");
    let f_b: Vec<f64> = rec
        .events
        .iter()
        .filter(|e| e.kind == EventKind::PhaseEnd)
        .filter_map(|e| e.data.get("F_breakaway").and_then(|v| v.as_f64()))
        .collect();
    assert_eq!(f_b.len(), 2);
    let ph = &phases[at];
    let amplitude = ph.f64("amplitude").unwrap();
    assert!((amplitude - 0.25 * f_b[0].min(f_b[1])).abs() < 1e-9, "{amplitude} of {f_b:?}");
    let (t0, t1) = (ph.t_start, ph.t_end.unwrap());
    assert!((t1 - t0 - 2.0).abs() < 2e-3, "{t0}..{t1}");
    let rig = config::rigfile::load(&ufsc()).unwrap().rig;
    let area = |c| rig.cylinder.area(c);
    use model::rig::Chamber::*;
    let sp = rec.setpoints();
    let t = rec.setpoint.t();
    let inside: Vec<&recording::Setpoint> =
        t.iter().zip(&sp).filter(|(&s, _)| s >= t0 && s < t1).map(|(_, v)| v).collect();
    let p_bd: Vec<f64> = inside.iter().map(|s| s.p_bd_set.unwrap()).collect();
    let p_ac: Vec<f64> = inside.iter().map(|s| s.p_ac_set.unwrap()).collect();
    let swing = (p_bd.iter().copied().fold(f64::MIN, f64::max) - p_bd.iter().copied().fold(f64::MAX, f64::min)) / 2.0;
    assert!((swing * (area(B) + area(D)) / amplitude - 1.0).abs() < 0.01, "B/D swing {swing} Pa for {amplitude} N");
    assert!(p_ac.iter().all(|&p| (p - p_ac[0]).abs() < 1e-6), "A and C held");
    assert!((p_bd[0] - 5e5).abs() < 1.0 && (p_bd[p_bd.len() - 1] - 5e5).abs() < 100.0, "tapered from and to rest");
    let x = slice(&rec, "x", t0, t1);
    let x_span = x.iter().copied().fold(f64::MIN, f64::max) - x.iter().copied().fold(f64::MAX, f64::min);
    assert!(x_span > 20e-6 && x_span < 1e-3, "the rod springs on its bristles, no sliding: {x_span} m");
}
