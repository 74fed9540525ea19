//! # model — physics and control of the DEHA bench
//!
//! No I/O: every input is a [`rig::Rig`] (SI units) and every output is a number.
//! Where to find things:
//! - [`components`]: one component, one file — orifice, seat valve, check valve,
//!   pump, relief valve, laminar leak, chamber node, LuGre friction, rod.
//! - [`network`]: the lumped hydraulic network (nodes with volume, elements between
//!   them, the rod) and its right-hand side and Jacobian.
//! - [`solver`]: the stiff integrator (linearly implicit Rosenbrock, adaptive step,
//!   breakpoints at valve edges, end-stop events).
//! - [`circuits`]: the DEHA bench and the four identification benches.
//! - [`velocity_set`], [`controller`]: what the digital actuator can do and how the
//!   1 kHz controller chooses among it.
//! - [`channel`]: the reserved sensor channels of the recording format.
//! - [`energy`]: hydraulic input, mechanical output, dissipation.
//! - [`experiment`]: reference profiles and a closed-loop runner.

pub mod channel;
pub mod circuits;
pub mod components;
pub mod controller;
pub mod energy;
pub mod experiment;
pub mod network;
pub mod rig;
pub mod solver;
pub mod velocity_set;

pub use channel::Channel;
pub use rig::{Chamber, Rig, Valve};
