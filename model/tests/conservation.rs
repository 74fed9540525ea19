//! Fluid volume balance of every node over a closed-loop run:
//! inflows − outflows − compression − piston displacement = 0.
//!
//! The incidence of each element (which node it drains and which it fills) is taken
//! from the element's declared ports, independently of how the right-hand side
//! assembles the node equations; the displacement is also checked against the chamber
//! geometry and the compression of constant-volume nodes against V/β·Δp.

use model::circuits::deha::nodes;
use model::circuits::DehaBench;
use model::components::node::Volume;
use model::controller::Controller;
use model::experiment::Profile;
use model::network::Port;
use model::rig::reference::ufsc;
use model::solver::SolverOptions;

#[test]
fn volume_balance_of_every_node_closes() {
    let mut rig = ufsc();
    // A pressurised reservoir keeps the fixed-volume nodes above 0 bar gauge, where
    // their compression is exactly V/β·Δp.
    rig.tank_pressure = 10e5;
    use model::experiment::Segment::*;
    let reference = Profile {
        initial: 0.05,
        segments: vec![
            Hold { duration: 1.0 },
            Step { to: 0.12 },
            Hold { duration: 5.0 },
            Step { to: 0.06 },
            Hold { duration: 6.0 },
        ],
    };
    let mut bench = DehaBench::new(&rig, 0.05, 0.0, SolverOptions::default());
    bench.integ.track_volumes = true;
    let mut ctrl = Controller::new(&rig, &rig.controller);
    let y0 = bench.integ.y.clone();
    let x0 = bench.state().x;
    // 12 s: the first step out and back (motion, stops, valve edges).
    let mut p_min = vec![f64::INFINITY; bench.net.nodes.len()];
    for k in 0..12_000 {
        let t = k as f64 * 1e-3;
        let out = ctrl.step(t, reference.value(t), bench.state().x);
        bench.command(&out.commands);
        bench.advance((k + 1) as f64 * 1e-3).unwrap();
        for (m, p) in p_min.iter_mut().zip(&bench.integ.y) {
            *m = m.min(*p);
        }
    }
    let mut fixed_checked = 0;
    let net = &bench.net;
    let q = &bench.integ.integrals;
    let y1 = &bench.integ.y;
    let x1 = bench.state().x;
    assert!((x1 - x0).abs() > 0.01, "the rod should have moved");
    for (i, node) in net.nodes.iter().enumerate() {
        let mut inflow = 0.0;
        let mut throughput = 0.0;
        for (e, el) in net.elements.iter().enumerate() {
            let v = q.element_flow[e];
            if el.b == Port::Node(i) {
                inflow += v;
                throughput += v.abs();
            }
            if el.a == Port::Node(i) {
                inflow -= v;
                throughput += v.abs();
            }
        }
        let comp = q.node_compression[i];
        let disp = q.node_displacement[i];
        let residual = inflow - comp - disp;
        let scale = throughput.max(comp.abs()).max(disp.abs()).max(1e-12);
        eprintln!("node {}: relative residual {:.1e}", node.name, residual.abs() / scale);
        assert!(residual.abs() <= 1e-9 * scale, "node {}: residual {residual:e} m³ of {scale:e} m³", node.name);
        // Displacement against the geometry; compression of fixed volumes against V/β·Δp.
        let (v0, _) = node.volume.at(x0);
        let (v1, _) = node.volume.at(x1);
        assert!(
            (disp - (v1 - v0)).abs() <= 1e-9 * (v1 - v0).abs().max(1e-9),
            "node {}: displacement {disp:e} vs ΔV {:e}",
            node.name,
            v1 - v0
        );
        if let Volume::Fixed(v) = node.volume {
            // β_eff = β only while the node stayed above 0 bar gauge.
            if p_min[i] > 0.5e5 {
                fixed_checked += 1;
                let expect = v / rig.fluid.bulk_modulus * (y1[i] - y0[i]);
                assert!(
                    (comp - expect).abs() <= 1e-9 * expect.abs().max(1e-12) + 1e-18,
                    "node {}: compression {comp:e} vs {expect:e}",
                    node.name
                );
            }
        }
    }
    assert!(p_min[nodes::S] > 0.5e5 && fixed_checked >= 1);
}
