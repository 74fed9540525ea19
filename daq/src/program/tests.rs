use super::timeline::{Step, Timeline};
use super::*;

/// Plays a program for `n` ticks of 1 ms, returning every tick's output.
fn play(p: &mut dyn Program, values: &[f64], n: usize) -> Vec<Output> {
    let mut out = Output::default();
    (0..n)
        .map(|k| {
            out.events.clear();
            out.configure = None;
            p.tick(k as f64 * 1e-3, values, &mut out);
            out.clone()
        })
        .collect()
}

#[test]
fn timeline_steps_last_their_ticks_and_windows_pair_up() {
    let mut a = Step::new(0.003);
    a.commands[0] = true;
    let b = Step::new(0.002).window("w", data! {"n": 1u64});
    let mut tl = Timeline::new(vec![a, b]);
    let mut out = Output::default();
    let mut seen = Vec::new();
    for k in 0..7 {
        out.events.clear();
        tl.tick(k as f64 * 1e-3, &mut out);
        seen.push((out.commands[0], out.events.iter().map(|e| e.kind).collect::<Vec<_>>(), out.done));
    }
    use recording::EventKind::*;
    assert_eq!(seen[0], (true, vec![], false));
    assert_eq!(seen[2], (true, vec![], false));
    assert_eq!(seen[3], (false, vec![PhaseStart], false));
    assert_eq!(seen[4], (false, vec![], false));
    assert_eq!(seen[5], (false, vec![PhaseEnd], true));
}

#[test]
fn flow_sequence_opens_the_valve_before_the_flow_and_marks_every_step() {
    let s = config::experiment::FlowCoefficientExperiment {
        valves: vec![model::Valve::PA, model::Valve::P2],
        directions: vec![true, false],
        flows: vec![1e-4, 2e-4],
        hold: 0.01,
        rest: 0.005,
        tare: 0.0,
    };
    let mut p = flow_coefficient(&s);
    let n = (p.planned_duration() / 1e-3).round() as usize + 2;
    let outs = play(&mut p, &[], n);
    assert!(outs.last().unwrap().done);
    let starts: usize = outs
        .iter()
        .map(|o| o.events.iter().filter(|e| e.name == "flow" && e.kind == recording::EventKind::PhaseStart).count())
        .sum();
    let ends: usize =
        outs.iter().map(|o| o.events.iter().filter(|e| e.kind == recording::EventKind::PhaseEnd).count()).sum();
    assert_eq!((starts, ends), (8, 8));
    // Whenever there is flow, the valve under test is held open; V_PA energised,
    // the normally-open 1V2 de-energised.
    for o in &outs {
        if o.apparatus.flow > 0.0 {
            assert!(o.commands[model::Valve::PA.index()] || !o.commands.iter().any(|&c| c));
        }
    }
    assert_eq!(outs.iter().filter(|o| o.configure.is_some()).count(), 4);
}

#[test]
fn friction_search_without_motion_warns_and_skips_the_direction() {
    use config::experiment::{BreakawaySearch, DriveForces, FrictionMapExperiment, FrictionSupply};
    let rig = config::rigfile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml"))
        .unwrap()
        .rig;
    let s = FrictionMapExperiment {
        supply: FrictionSupply::ConstantAc(20e5),
        forces: DriveForces::Breakaway(BreakawaySearch {
            ramp: 2000.0,
            from: 0.0,
            motion: 1e-3,
            max_velocity: 0.13,
            max_drive: Some(3000.0),
        }),
        hold: 1.0,
        travel: (0.02, 0.18),
        return_drive: 2000.0,
        supply_k: 2e-7,
        tare: 0.0,
        span_pressure: 0.0,
        presliding: None,
    };
    let mut p = FrictionMapProgram::new(s, &rig);
    p.bind(&["x".to_string()]).unwrap();
    // A rod that never moves (at the low end: the forward return move is done at once,
    // the backward one times out).
    let n = (p.max_duration() / 1e-3) as usize;
    let outs = play(&mut p, &[0.01], n);
    let done = outs.iter().position(|o| o.done).expect("the sequence ends");
    let events: Vec<&recording::Event> = outs[..=done].iter().flat_map(|o| &o.events).collect();
    let names: Vec<(&str, recording::EventKind)> = events.iter().map(|e| (e.name.as_str(), e.kind)).collect();
    use recording::EventKind::*;
    assert_eq!(
        names,
        [
            ("friction-breakaway", PhaseStart),
            ("friction-breakaway", PhaseEnd),
            ("no_breakaway", Warning),
            ("return_timeout", Warning),
            ("friction-breakaway", PhaseStart),
            ("friction-breakaway", PhaseEnd),
            ("no_breakaway", Warning),
        ]
    );
    assert!(events.iter().all(|e| !e.data.contains_key("F_breakaway")), "no breakaway, no F_breakaway");
    // The ramp goes up to max_drive and no further: p_BD of 3000 N forward, -3000 N backward.
    let area = |c| rig.cylinder.area(c);
    use model::rig::Chamber::*;
    let (a_ac, a_bd) = (area(A) + area(C), area(B) + area(D));
    let p_bd: Vec<f64> = outs[..=done].iter().map(|o| o.apparatus.p_bd).collect();
    let lo = p_bd.iter().copied().fold(f64::MAX, f64::min);
    let hi = p_bd.iter().copied().fold(f64::MIN, f64::max);
    assert!((lo - (20e5 * a_ac - 3000.0) / a_bd).abs() < 1.0, "{lo}");
    assert!((hi - (20e5 * a_ac + 3000.0) / a_bd).abs() < 1.0, "{hi}");
}

fn events(outs: &[Output]) -> Vec<recording::Event> {
    outs.iter().flat_map(|o| o.events.clone()).collect()
}

/// With a tare of `d` the program's outputs after the tare are those without one,
/// `d` (plus the closing step) later: same commands, apparatus, setpoints, events
/// (names, kinds, data) and configure requests; before it the bench is at rest and
/// the tare phase is marked with its rest channels.
fn tare_shifts_the_sequence(
    untared: &mut dyn Program,
    tared: &mut dyn Program,
    shift_ticks: usize,
    tare_ticks: usize,
    values: &[f64],
    channels: &[&str],
) -> Vec<Output> {
    let names: Vec<String> = channels.iter().map(|c| c.to_string()).collect();
    untared.bind(&names).unwrap();
    tared.bind(&names).unwrap();
    assert_eq!(untared.configuration().family(), tared.configuration().family());
    let n = (untared.planned_duration() / 1e-3).round() as usize + 2;
    let a = play(untared, values, n);
    let b = play(tared, values, n + shift_ticks);
    assert!(((tared.planned_duration() - untared.planned_duration()) - shift_ticks as f64 * 1e-3).abs() < 1e-9);
    for k in 0..n {
        let (x, y) = (&a[k], &b[k + shift_ticks]);
        assert_eq!(x.commands, y.commands, "tick {k}");
        assert_eq!(x.apparatus, y.apparatus, "tick {k}");
        assert_eq!(x.setpoint, y.setpoint, "tick {k}");
        assert_eq!(x.configure, y.configure, "tick {k}");
        assert_eq!(x.done, y.done, "tick {k}");
        let strip = |o: &Output| o.events.iter().map(|e| (e.kind, e.name.clone(), e.data.clone())).collect::<Vec<_>>();
        let mut want = strip(x);
        if k == 0 && shift_ticks == tare_ticks {
            // The tare's phase_end comes in the same tick as the sequence's first.
            want.insert(0, (recording::EventKind::PhaseEnd, "tare".into(), Default::default()));
            let mut got = strip(y);
            got[0].2 = Default::default();
            assert_eq!(want, got, "tick {k}");
        } else {
            assert_eq!(want, strip(y), "tick {k}");
        }
        for e in &y.events {
            assert_eq!(e.t, (k + shift_ticks) as f64 * 1e-3, "events at their tick's time");
        }
    }
    let tare: Vec<recording::Event> = events(&b).into_iter().filter(|e| e.name == "tare").collect();
    assert_eq!(tare.len(), 2);
    assert_eq!((tare[0].kind, tare[0].t), (recording::EventKind::PhaseStart, 0.0));
    assert_eq!(tare[1].kind, recording::EventKind::PhaseEnd);
    assert!((tare[1].t - tare_ticks as f64 * 1e-3).abs() < 1e-12);
    assert_eq!(tare[0].data, tare[1].data);
    assert_eq!(tare[0].data["experiment"], "tare");
    b[..tare_ticks].to_vec()
}

fn rest_of(p: &[Output]) -> (Vec<String>, Vec<f64>) {
    let e = &p[0].events[0];
    let names = e.data["rest_channels"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    let values = e.data["rest_values"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    (names, values)
}

#[test]
fn flow_tare_holds_the_first_valve_open_without_flow_then_the_sequence_runs_unchanged() {
    let mut s = config::experiment::FlowCoefficientExperiment {
        valves: vec![model::Valve::RB, model::Valve::P2],
        directions: vec![false, true],
        flows: vec![1e-4, 2e-4],
        hold: 0.01,
        rest: 0.005,
        tare: 0.0,
    };
    let mut a = flow_coefficient(&s);
    s.tare = 0.02;
    let mut b = flow_coefficient(&s);
    // The run records no q_m: the tare lists the pressures only.
    let tare = tare_shifts_the_sequence(&mut a, &mut b, 20, 20, &[], &["p_v1", "p_v2", "x"]);
    assert_eq!(rest_of(&tare), (vec!["p_v1".to_string(), "p_v2".to_string()], vec![0.0, 0.0]));
    assert_eq!(
        b.configuration(),
        crate::backend::Configuration::FlowCoefficient { valve: model::Valve::RB, from_port_1: false }
    );
    for o in &tare {
        assert_eq!(o.apparatus.flow, 0.0);
        assert_eq!(o.commands, flow::held_open(model::Valve::RB));
        assert_eq!(o.setpoint.q_set, Some(0.0));
    }
}

#[test]
fn timing_tare_vents_port_1_without_flow_then_closes_the_valve_before_the_sequence() {
    let mut s = config::experiment::ValveTimingExperiment {
        valves: vec![model::Valve::PC],
        flow: 2e-4,
        bypass_pressure: 40e5,
        cycles: 2,
        on_time: 0.01,
        off_time: 0.01,
        settle: 0.01,
        tare: 0.0,
    };
    let mut a = valve_timing(&s);
    s.tare = 0.03;
    let mut b = valve_timing(&s);
    let close = (tare::TIMING_VENT_CLOSE / 1e-3).round() as usize;
    let tare = tare_shifts_the_sequence(&mut a, &mut b, 30 + close, 30, &[], &["p_v1"]);
    assert_eq!(rest_of(&tare), (vec!["p_v1".to_string()], vec![0.0]));
    let crate::backend::Configuration::ValveTiming { valve, flow, .. } = b.configuration() else { panic!("timing") };
    assert_eq!((valve, flow), (model::Valve::PC, 0.0), "no flow during the tare");
    for o in &tare {
        assert!(o.commands[model::Valve::PC.index()], "the valve under test vents port 1");
        assert_eq!(o.setpoint.valve_cmd, Some(1));
    }
    // Then de-energised, still unplumbed, until the sequence re-plumbs with its flow.
    let outs = play(&mut valve_timing(&s), &[], 30 + close + 1);
    for o in &outs[31..30 + close] {
        assert_eq!((o.commands, o.configure), ([false; 11], None));
    }
    assert!(matches!(
        outs[30 + close].configure,
        Some(crate::backend::Configuration::ValveTiming { flow, .. }) if flow == 2e-4
    ));
}

#[test]
fn leakage_tare_lists_only_the_reservoir_pressure_and_zero_disables_it() {
    let rig = config::rigfile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml"))
        .unwrap()
        .rig;
    let mut s = config::experiment::PumpLeakageExperiment {
        pumps: vec![1, 2],
        pressures: vec![10e5, 30e5],
        hold: 0.01,
        rest: 0.005,
        tare: 0.0,
    };
    let mut a = pump_leakage(&s, &rig);
    s.tare = 0.01;
    let mut b = pump_leakage(&s, &rig);
    let chans = ["p_1", "p_2", "p_3", "p_T", "q_m", "n_p"];
    let tare = tare_shifts_the_sequence(&mut a, &mut b, 10, 10, &[], &chans);
    assert_eq!(rest_of(&tare), (vec!["p_T".to_string()], vec![0.0]));
    for o in &tare {
        assert_eq!((o.commands, o.apparatus.p_set), ([false; 11], 0.0), "pumps unloaded, valve fully open");
    }
    // tare = 0: no tare phase, the sequence from the first tick.
    s.tare = 0.0;
    let outs = play(&mut pump_leakage(&s, &rig), &[], 30);
    assert!(outs[0].events.is_empty() && outs[0].commands[model::Valve::P2.index()], "the run-in at once");
    assert!(events(&outs).iter().all(|e| e.name != "tare"));
}

#[test]
fn friction_tare_puts_both_sources_at_tank_then_maps_as_before() {
    use config::experiment::{DriveForces, FrictionMapExperiment, FrictionSupply};
    let rig = config::rigfile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml"))
        .unwrap()
        .rig;
    let mut s = FrictionMapExperiment {
        supply: FrictionSupply::ConstantAc(20e5),
        forces: DriveForces::Fixed(vec![500.0]),
        hold: 0.05,
        travel: (0.02, 0.18),
        return_drive: 2000.0,
        supply_k: 2e-7,
        tare: 0.0,
        span_pressure: 0.0,
        presliding: None,
    };
    let mut a = FrictionMapProgram::new(s.clone(), &rig);
    s.tare = 0.04;
    let mut b = FrictionMapProgram::new(s, &rig);
    // A rod at the low end: the forward return is done at once, the backward times out.
    let tare = tare_shifts_the_sequence(&mut a, &mut b, 40, 40, &[0.01, 1e5], &["x", "p_A", "p_B", "p_C", "p_D"]);
    let want: Vec<String> = ["p_A", "p_B", "p_C", "p_D"].iter().map(|c| c.to_string()).collect();
    assert_eq!(rest_of(&tare), (want, vec![0.0; 4]));
    for o in &tare {
        assert_eq!((o.apparatus.p_ac, o.apparatus.p_bd), (0.0, 0.0));
    }
}
