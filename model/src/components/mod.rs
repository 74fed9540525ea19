//! Hydraulic and mechanical components, one per file, each with its equations in
//! its doc comment. Components are pure functions of their ports' states (plus, for
//! the seat valve, its own actuator state) returning flow or force **and the partial
//! derivatives** the implicit solver needs.

pub mod check_valve;
pub mod cylinder;
pub mod entrained_air;
pub mod flow_ripple;
pub mod friction_drift;
pub mod lag;
pub mod laminar;
pub mod lugre;
pub mod motor_pump;
pub mod node;
pub mod orifice;
pub mod pump;
pub mod relief;
pub mod rod;
pub mod seat_valve;
pub mod servo_valve;
pub mod transmitter;
pub mod valve_hysteresis;
pub mod variable_pump;

/// A flow from port a to port b with its partial derivatives.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Flow {
    /// Volumetric flow a → b [m³/s].
    pub q: f64,
    /// ∂q/∂p_a [m³/(s·Pa)].
    pub dq_dpa: f64,
    /// ∂q/∂p_b [m³/(s·Pa)].
    pub dq_dpb: f64,
}
