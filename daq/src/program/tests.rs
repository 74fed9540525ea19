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
    use config::experiment::{BreakawaySearch, DriveForces, FrictionMapExperiment};
    let rig = config::rigfile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml"))
        .unwrap()
        .rig;
    let s = FrictionMapExperiment {
        p_ac: 20e5,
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
