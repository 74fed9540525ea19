//! Seat-valve timing through the solver and check-valve behaviour.

use model::components::node::Volume;
use model::components::seat_valve::SeatValve;
use model::network::{ElementKind, Network};
use model::rig::reference::ufsc;
use model::rig::{CheckValveParams, Valve};
use model::solver::{Integrator, SolverOptions};

/// Solve (1 + u)·e^(−u) = 1 − level for u (critically damped step response).
fn crit_time(level: f64) -> f64 {
    let mut u: f64 = 1.0;
    for _ in 0..100 {
        let g = (1.0 + u) * (-u).exp() - (1.0 - level);
        let dg = -u * (-u).exp();
        u -= g / dg;
    }
    u
}

/// Flow through a valve between two constant pressures, sampled every `dt` after a
/// command edge at t = 0.001 s. Returns (t10, t90) of the flow change.
fn flow_crossings(valve: Valve, energise_first: bool) -> (f64, f64, f64, f64) {
    let rig = ufsc();
    let mut net = Network::new(rig.fluid.clone());
    // A tiny node between two boundaries keeps the network non-empty; the valve sees
    // the constant pressure drop of the boundaries.
    let _n = net.add_node("dummy", Volume::Fixed(1e-5));
    let hi = net.add_boundary("high", 20e5);
    let lo = net.add_boundary("low", 0.0);
    let start_energised = !energise_first;
    let (ei, vi) =
        net.add_seat_valve(valve.name(), hi, lo, SeatValve::at_rest(*rig.valve(valve), start_energised, 0.0));
    let mut integ = Integrator::new(&net, 0.0, vec![0.0], SolverOptions::default());
    let t_cmd = 0.001;
    integ.advance(&mut net, t_cmd).unwrap();
    net.valves[vi].command(t_cmd, energise_first);
    let q0 = net.element_flows(integ.t, &integ.y)[ei];
    let dt = 1e-6;
    let mut samples = Vec::new();
    let mut t = t_cmd;
    while t < t_cmd + 0.2 {
        t += dt;
        integ.advance(&mut net, t).unwrap();
        samples.push((t, net.element_flows(integ.t, &integ.y)[ei]));
    }
    let q1 = samples.last().unwrap().1;
    let cross = |lvl: f64| {
        let target = q0 + lvl * (q1 - q0);
        let w = samples.windows(2).find(|w| (w[0].1 - target) * (w[1].1 - target) <= 0.0).expect("crossing");
        let (ta, qa, tb, qb) = (w[0].0, w[0].1, w[1].0, w[1].1);
        ta + (target - qa) / (qb - qa) * (tb - ta) - t_cmd
    };
    (cross(0.1), cross(0.9), q0, q1)
}

#[test]
fn flow_follows_delay_plus_second_order_motion() {
    let rig = ufsc();
    let (u10, u90) = (crit_time(0.1), crit_time(0.9));
    for valve in [Valve::PA, Valve::RD, Valve::P2] {
        let p = rig.valve(valve);
        for energise in [true, false] {
            let (t10, t90, q0, q1) = flow_crossings(valve, energise);
            let (delay, omega) = if energise { (p.t_sod, p.omega_on) } else { (p.t_scd, p.omega_off) };
            let want10 = delay + u10 / omega;
            let want_rise = (u90 - u10) / omega;
            eprintln!(
                "{} energise={energise}: t10 error {:.2e} s, 10–90 error {:.2e} s",
                valve.name(),
                t10 - want10,
                (t90 - t10) - want_rise
            );
            assert!((t10 - want10).abs() < 1e-4, "{} energise={energise}: t10 {t10:.6} vs {want10:.6}", valve.name());
            assert!(
                ((t90 - t10) - want_rise).abs() < 1e-4,
                "{}: 10–90 {:.6} vs {want_rise:.6}",
                valve.name(),
                t90 - t10
            );
            // Opening direction: NC valves open when energised, NO valves close.
            let opens = energise != p.normally_open;
            assert_eq!(q1 > q0, opens, "{} energise={energise}: {q0} → {q1}", valve.name());
        }
    }
}

#[test]
fn check_valve_opens_at_cracking_and_never_passes_reverse_flow() {
    let rig = ufsc();
    for dynamic in [None, Some((314.15, 0.7))] {
        let params = CheckValveParams { dynamic, ..rig.pump_check };
        let mut net = Network::new(rig.fluid.clone());
        let up = net.add_node("up", Volume::Fixed(2e-5));
        let src = net.add_boundary("source", 0.0);
        let down = net.add_boundary("down", 0.0);
        net.add_element("feed", src, up, ElementKind::Orifice { k: 5e-7 });
        let ci = net.add_element("check", up, down, ElementKind::Check { params, state: None });
        let mut y = vec![0.0; net.state_len()];
        y[0] = 0.0;
        let mut integ = Integrator::new(&net, 0.0, y, SolverOptions::default());
        // Sweep the source from −20 bar to +20 bar and back, in 2 s each way.
        let mut t = 0.0;
        let mut opened_at = None;
        let mut min_q: f64 = 0.0;
        while t < 4.0 {
            t += 1e-3;
            let s = if t < 2.0 { -20e5 + 20e5 * t } else { 20e5 - 20e5 * (t - 2.0) };
            net.boundaries[0] = s;
            integ.advance(&mut net, t).unwrap();
            let dp = integ.y[0] - net.boundaries[1];
            let q = net.element_flows(integ.t, &integ.y)[ci];
            min_q = min_q.min(q);
            if q > 0.0 && opened_at.is_none() {
                opened_at = Some(dp);
            }
            if dp <= params.p_crack {
                assert!(q <= 0.0 || dynamic.is_some(), "flow {q} below cracking at Δp {dp}");
            }
            if dp <= 0.0 {
                assert_eq!(q, 0.0, "reverse flow {q} at Δp {dp} (dynamic: {dynamic:?})");
            }
        }
        assert!(min_q >= 0.0);
        let at = opened_at.expect("valve never opened");
        assert!((at - params.p_crack).abs() < 0.2e5, "opened at Δp {at} Pa, cracking {} Pa", params.p_crack);
    }
}
