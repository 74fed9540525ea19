//! `identify valve-timing` on a simulated valve-timing bench: the measured crossing
//! times against those of the noise-free transmitter signal at fine resolution.

mod common;

use common::*;
use identify::Report as _;
use model::rig::{Rig, Valve};
use std::sync::OnceLock;

const VALVES: [Valve; 2] = [Valve::PA, Valve::P1];

type Sim = (Rig, Trace, Vec<Vec<TrueEdge>>);

fn traces() -> &'static [Sim; 2] {
    static T: OnceLock<[Sim; 2]> = OnceLock::new();
    T.get_or_init(|| {
        let (a, b) = (truth_a(), truth_b());
        let (ta, ea) = timing_trace(&a, &VALVES, 4);
        let (tb, eb) = timing_trace(&b, &VALVES, 4);
        [(a, ta, ea), (b, tb, eb)]
    })
}

#[test]
fn crossing_times_within_half_a_millisecond_for_two_truths_and_seeds() {
    let dir = tempfile::tempdir().unwrap();
    for (ti, (_, tr, truth)) in traces().iter().enumerate() {
        for seed in [1, 2] {
            let p = dir.path().join(format!("t{ti}-{seed}.mcap"));
            tr.write(&p, seed, "valve-timing", |_, _| {});
            let r = identify::timing::identify(&dataset(&p)).unwrap();
            for w in &r.warnings {
                eprintln!("truth {ti} seed {seed} warning: {w}");
            }
            for (vi, v) in VALVES.iter().enumerate() {
                let st = r.valves[v.name()].stats();
                let te = &truth[vi];
                let mean = |en: bool, delay: bool| {
                    let x: Vec<f64> = te.iter().filter(|e| e.0 == en).map(|e| if delay { e.1 } else { e.2 }).collect();
                    x.iter().sum::<f64>() / x.len() as f64
                };
                let want = [mean(true, true), mean(true, false), mean(false, true), mean(false, false)];
                for k in 0..4 {
                    let s = st[k].expect("every timing measured");
                    let err = s.mean - want[k];
                    eprintln!(
                        "truth {ti} seed {seed} {} {}: {:.3} ms (std {:.3}, n {}), true {:.3} ms, error {:+.3} ms",
                        v.name(),
                        identify::timing::TIMINGS[k],
                        s.mean * 1e3,
                        s.std * 1e3,
                        s.n,
                        want[k] * 1e3,
                        err * 1e3
                    );
                    assert_eq!(s.n, 4);
                    assert!(err.abs() < 0.5e-3, "{} {}: error {err}", v.name(), identify::timing::TIMINGS[k]);
                }
            }
        }
    }
}

#[test]
fn write_back_matches_the_measured_crossing_times() {
    let dir = tempfile::tempdir().unwrap();
    let (truth, tr, _) = &traces()[1];
    let p = dir.path().join("t.mcap");
    tr.write(&p, 4, "valve-timing", |_, _| {});
    let r = identify::timing::identify(&dataset(&p)).unwrap();
    for v in VALVES {
        eprintln!("{} setup {:?}", v.name(), identify::timing_match::estimate_setup(&r, v.name()));
    }
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, rig_text().replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")).unwrap();
    let changes = r.write_rig(&rig).unwrap();
    assert_eq!(changes.len(), 12, "{changes:?}");
    let rf = config::rigfile::load(&rig).unwrap();
    let tau = 1e-3;
    for v in VALVES {
        let st = r.valves[v.name()].stats();
        let setup0 = identify::timing_match::estimate_setup(&r, v.name()).unwrap();
        let p = rf.rig.valve(v);
        // The write-back chose a bench volume at or below the estimate: the one
        // whose model reproduces the measured times with the written parameters.
        let (d_on, m_on, d_off, m_off) = (0..10)
            .filter_map(|k| {
                let setup = model::circuits::timing_bench::TimingBenchSetup {
                    volume: setup0.volume * 0.5f64.powi(k),
                    ..setup0
                };
                let bm = identify::timing_match::BenchModel::new(&rf.rig, v, setup, tau).ok()?.with_sampling(1e-3, 0.0);
                let (a, b) = bm.times(true, p.t_sod, p.omega_on).ok()?;
                let (c, d) = bm.times(false, p.t_scd, p.omega_off).ok()?;
                let ok = (a - st[0].unwrap().mean).abs() < 1e-4 && (b - st[1].unwrap().mean).abs() < 1e-4;
                ok.then_some((a, b, c, d))
            })
            .next()
            .expect("a bench volume that reproduces the measured times");
        let t = truth.valve(v);
        eprintln!(
            "{}: written t_SOD {:.3} ms ω_on {:.0} t_SCD {:.3} ms ω_off {:.0}; truth {:.3} ms {:.0} {:.3} ms {:.0}",
            v.name(),
            p.t_sod * 1e3,
            p.omega_on,
            p.t_scd * 1e3,
            p.omega_off,
            t.t_sod * 1e3,
            t.omega_on,
            t.t_scd * 1e3,
            t.omega_off
        );
        for (sim, meas) in [(d_on, st[0]), (m_on, st[1]), (d_off, st[2]), (m_off, st[3])] {
            let meas = meas.unwrap().mean;
            assert!((sim - meas).abs() < 1e-4, "simulated {sim} vs measured {meas}");
        }
    }
}

#[test]
fn write_back_with_the_bench_volume_recovers_delay_and_omega() {
    let dir = tempfile::tempdir().unwrap();
    let (truth, tr, _) = &traces()[0];
    let p = dir.path().join("t.mcap");
    tr.write(&p, 5, "valve-timing", |_, _| {});
    let mut r = identify::timing::identify(&dataset(&p)).unwrap();
    r.bench = identify::timing::BenchKnown { volume: Some(5e-5), flow: Some(0.7 * 20.0 / 60_000.0) };
    let rig = dir.path().join("rig.toml");
    std::fs::write(&rig, rig_text().replace("virtual_twin = \"virtual/ufsc-deha.toml\"", "")).unwrap();
    r.write_rig(&rig).unwrap();
    let rf = config::rigfile::load(&rig).unwrap();
    for v in VALVES {
        let (got, want) = (rf.rig.valve(v), truth.valve(v));
        let rel = |a: f64, b: f64| (a - b) / b;
        eprintln!(
            "{}: t_SOD {:.3} ms (true {:.3}), omega_on {:.1} (true {:.1}), t_SCD {:.3} ms (true {:.3}), omega_off {:.1} (true {:.1})",
            v.name(),
            got.t_sod * 1e3,
            want.t_sod * 1e3,
            got.omega_on,
            want.omega_on,
            got.t_scd * 1e3,
            want.t_scd * 1e3,
            got.omega_off,
            want.omega_off
        );
        assert!((got.t_sod - want.t_sod).abs() < 0.5e-3 && (got.t_scd - want.t_scd).abs() < 0.5e-3);
        assert!(rel(got.omega_on, want.omega_on).abs() < 0.2 && rel(got.omega_off, want.omega_off).abs() < 0.2);
    }
}
