//! Friction-map bench (MODEL.md §7): the cylinder with chambers A and C fed from one
//! pressure source and B and D from another (an external power unit) through supply
//! restrictions, no load. At a steady velocity the friction force equals the
//! hydraulic force `F_h` measured from the chamber pressures. The restrictions make
//! the velocity flow-limited, so low velocities on the falling Stribeck branch are
//! stable and can be mapped.

use crate::components::node::Volume;
use crate::components::rod::{Rod, StopState};
use crate::network::{ElementKind, Network, Port, RodCoupling};
use crate::rig::{Chamber, Imperfections, Rig};
use crate::solver::{Integrator, SolverError, SolverOptions};

/// Bench set-up (not part of the rig under test).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionBenchSetup {
    /// Flow coefficient of each supply restriction [m³/(s·Pa^0.5)].
    pub supply_k: f64,
}

/// State of the friction bench.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionBenchState {
    /// Time [s].
    pub t: f64,
    /// Rod position [m].
    pub x: f64,
    /// Rod velocity [m/s].
    pub v: f64,
    /// Chamber pressures [Pa].
    pub p_chambers: [f64; 4],
    /// Hydraulic force [N].
    pub f_h: f64,
    /// Rod held at a stop.
    pub at_stop: bool,
}

/// The simulated friction bench.
#[derive(Debug, Clone)]
pub struct FrictionBench {
    /// Network.
    pub net: Network,
    /// Integrator.
    pub integ: Integrator,
    src_ac: usize,
    src_bd: usize,
}

impl FrictionBench {
    /// Bench with the rod at `x0` and both sources at `p0`.
    pub fn new(rig: &Rig, setup: FrictionBenchSetup, x0: f64, p0: f64, opts: SolverOptions) -> FrictionBench {
        Self::with_imperfections(rig, &Imperfections::default(), setup, x0, p0, opts)
    }

    /// As [`FrictionBench::new`], with a virtual rig's imperfections where this bench
    /// has them: entrained air in the chambers, friction drift on the rod.
    pub fn with_imperfections(
        rig: &Rig,
        imp: &Imperfections,
        setup: FrictionBenchSetup,
        x0: f64,
        p0: f64,
        opts: SolverOptions,
    ) -> FrictionBench {
        let mut net = Network::new(rig.fluid.clone());
        let cyl = &rig.cylinder;
        for ch in Chamber::ALL {
            let i = ch as usize;
            net.add_node(
                ch.name(),
                Volume::Chamber {
                    dead: cyl.dead_volumes[i],
                    area: cyl.areas[i],
                    stroke: cyl.stroke,
                    grows: ch.grows_forward(),
                },
            );
        }
        let ac = net.add_boundary("p_AC source", p0);
        let bd = net.add_boundary("p_BD source", p0);
        for ch in Chamber::ALL {
            let src = if ch.grows_forward() { ac } else { bd };
            net.add_element(
                &format!("supply {}", ch.name()),
                src,
                Port::Node(ch as usize),
                ElementKind::Orifice { k: setup.supply_k },
            );
        }
        for (k, (a, b)) in [(0, 1), (1, 2), (2, 3)].iter().enumerate() {
            net.add_element("leak", Port::Node(*a), Port::Node(*b), ElementKind::Laminar { c: cyl.leakage[k] });
        }
        net.set_rod(RodCoupling {
            rod: Rod { mass: rig.mass, stroke: cyl.stroke, friction: rig.friction },
            chambers: Chamber::ALL
                .iter()
                .map(|&c| (c as usize, cyl.area(c), if c.grows_forward() { 1.0 } else { -1.0 }))
                .collect(),
        });
        net.add_imperfections(imp, &[], &[]);
        let mut y = vec![p0; net.state_len()];
        let ri = net.rod_index().expect("rod");
        y[ri] = x0;
        y[ri + 1] = 0.0;
        y[ri + 2] = net.hydraulic_force(&y) / rig.friction.positive.sigma0;
        let integ = Integrator::new(&net, 0.0, y, opts);
        let (Port::Boundary(src_ac), Port::Boundary(src_bd)) = (ac, bd) else { unreachable!() };
        FrictionBench { net, integ, src_ac, src_bd }
    }

    /// Set the source pressures [Pa].
    pub fn set_pressures(&mut self, p_ac: f64, p_bd: f64) {
        self.net.boundaries[self.src_ac] = p_ac;
        self.net.boundaries[self.src_bd] = p_bd;
    }

    /// Integrate to `t_end`.
    pub fn advance(&mut self, t_end: f64) -> Result<(), SolverError> {
        self.integ.advance(&mut self.net, t_end)
    }

    /// Current state.
    pub fn state(&self) -> FrictionBenchState {
        let y = &self.integ.y;
        let ri = self.net.rod_index().expect("rod");
        FrictionBenchState {
            t: self.integ.t,
            x: y[ri],
            v: y[ri + 1],
            p_chambers: [y[0], y[1], y[2], y[3]],
            f_h: self.net.hydraulic_force(y),
            at_stop: self.net.stop != StopState::Free,
        }
    }
}
