//! Rig parameters in SI units: everything MODEL.md §6 documents, plus every
//! **assumption** of MODEL.md as an explicit field (never a constant in code).
//!
//! These are plain data. Parsing rig files (units, line numbers, validation) is the
//! job of the `bench` crate; this crate only computes with the values.

/// The eleven valves of the DEHA bench, in the order of `deha.Command` (FORMAT.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Valve {
    /// Pump line → chamber A.
    PA,
    /// Chamber A → reservoir.
    RA,
    /// Pump line → chamber B.
    PB,
    /// Chamber B → reservoir.
    RB,
    /// Pump line → chamber C.
    PC,
    /// Chamber C → reservoir.
    RC,
    /// Pump line → chamber D.
    PD,
    /// Chamber D → reservoir.
    RD,
    /// Pump 1 valve `1V1` (normally open: de-energised = pump 1 to tank).
    P1,
    /// Pump 2 valve `1V2`.
    P2,
    /// Pump 3 valve `1V3`.
    P3,
}

impl Valve {
    /// All valves in `deha.Command` order.
    pub const ALL: [Valve; 11] = [
        Valve::PA,
        Valve::RA,
        Valve::PB,
        Valve::RB,
        Valve::PC,
        Valve::RC,
        Valve::PD,
        Valve::RD,
        Valve::P1,
        Valve::P2,
        Valve::P3,
    ];
    /// The eight LCU (limitation and control unit) seat valves.
    pub const LCU: [Valve; 8] =
        [Valve::PA, Valve::RA, Valve::PB, Valve::RB, Valve::PC, Valve::RC, Valve::PD, Valve::RD];
    /// The three pump valves.
    pub const PUMP: [Valve; 3] = [Valve::P1, Valve::P2, Valve::P3];

    /// Name as used in rig files and recordings (`V_PA`, …, `1V1`).
    pub fn name(self) -> &'static str {
        match self {
            Valve::PA => "V_PA",
            Valve::RA => "V_RA",
            Valve::PB => "V_PB",
            Valve::RB => "V_RB",
            Valve::PC => "V_PC",
            Valve::RC => "V_RC",
            Valve::PD => "V_PD",
            Valve::RD => "V_RD",
            Valve::P1 => "1V1",
            Valve::P2 => "1V2",
            Valve::P3 => "1V3",
        }
    }

    /// Parse a valve name (`V_PA` … `1V3`).
    pub fn from_name(name: &str) -> Option<Valve> {
        Valve::ALL.into_iter().find(|v| v.name() == name)
    }

    /// Index in [`Valve::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// True for the pump valves `1V1..1V3`.
    pub fn is_pump_valve(self) -> bool {
        matches!(self, Valve::P1 | Valve::P2 | Valve::P3)
    }

    /// For an LCU valve: its chamber and whether it is the supply (`V_P`) valve.
    pub fn lcu_chamber(self) -> Option<(Chamber, bool)> {
        Some(match self {
            Valve::PA => (Chamber::A, true),
            Valve::RA => (Chamber::A, false),
            Valve::PB => (Chamber::B, true),
            Valve::RB => (Chamber::B, false),
            Valve::PC => (Chamber::C, true),
            Valve::RC => (Chamber::C, false),
            Valve::PD => (Chamber::D, true),
            Valve::RD => (Chamber::D, false),
            _ => return None,
        })
    }

    /// Supply valve `V_Pj` of a chamber.
    pub fn supply(ch: Chamber) -> Valve {
        [Valve::PA, Valve::PB, Valve::PC, Valve::PD][ch as usize]
    }

    /// Return valve `V_Rj` of a chamber.
    pub fn ret(ch: Chamber) -> Valve {
        [Valve::RA, Valve::RB, Valve::RC, Valve::RD][ch as usize]
    }
}

/// The four chambers of the cylinder. A and C grow with x; B and D shrink.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Chamber {
    /// Grows with x.
    A,
    /// Shrinks with x.
    B,
    /// Grows with x.
    C,
    /// Shrinks with x.
    D,
}

impl Chamber {
    /// All chambers, A..D.
    pub const ALL: [Chamber; 4] = [Chamber::A, Chamber::B, Chamber::C, Chamber::D];
    /// True for the chambers that grow with x (A, C).
    pub fn grows_forward(self) -> bool {
        matches!(self, Chamber::A | Chamber::C)
    }
    /// Letter name.
    pub fn name(self) -> &'static str {
        ["A", "B", "C", "D"][self as usize]
    }
}

/// Hydraulic fluid.
#[derive(Debug, Clone, PartialEq)]
pub struct Fluid {
    /// Bulk modulus β [Pa].
    pub bulk_modulus: f64,
    /// Density ρ [kg/m³].
    pub density: f64,
    /// Vapour pressure, gauge [Pa] (≈ −1 bar). No node may fall below it.
    pub vapour_pressure: f64,
    /// Pressure drop below which orifice flow is regularised (laminar transition) [Pa].
    pub laminar_transition: f64,
}

/// Four-chamber cylinder geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Cylinder {
    /// Piston areas A_A, A_B, A_C, A_D [m²].
    pub areas: [f64; 4],
    /// Stroke l [m].
    pub stroke: f64,
    /// Dead volumes V0A..V0D [m³].
    pub dead_volumes: [f64; 4],
    /// Laminar internal leakage coefficients C_LAB, C_LBC, C_LCD [m³/(s·Pa)].
    pub leakage: [f64; 3],
}

impl Cylinder {
    /// Area of a chamber [m²].
    pub fn area(&self, ch: Chamber) -> f64 {
        self.areas[ch as usize]
    }
    /// Hydraulic force on the rod `F_h = A_A p_A − A_B p_B + A_C p_C − A_D p_D` [N]
    /// for the chamber pressures `p` in the order A, B, C, D [Pa] (positive forward).
    pub fn hydraulic_force(&self, p: [f64; 4]) -> f64 {
        let a = self.areas;
        a[0] * p[0] - a[1] * p[1] + a[2] * p[2] - a[3] * p[3]
    }
    /// Chamber volume at rod position x [m³].
    pub fn volume(&self, ch: Chamber, x: f64) -> f64 {
        let i = ch as usize;
        if ch.grows_forward() {
            self.dead_volumes[i] + self.areas[i] * x
        } else {
            self.dead_volumes[i] + self.areas[i] * (self.stroke - x)
        }
    }
}

/// One direction's LuGre parameter set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LuGreSet {
    /// Bristle stiffness σ0 [N/m].
    pub sigma0: f64,
    /// Bristle damping σ1 [N·s/m].
    pub sigma1: f64,
    /// Viscous coefficient σ2 [N·s/m].
    pub sigma2: f64,
    /// Static (breakaway) force F_S [N].
    pub f_s: f64,
    /// Coulomb force F_C [N].
    pub f_c: f64,
    /// Stribeck velocity v_s [m/s].
    pub v_s: f64,
    /// Stribeck exponent α [-].
    pub alpha: f64,
}

/// Asymmetric LuGre friction: one parameter set per direction of motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Friction {
    /// Set used for v > 0 (and at v = 0 before any motion).
    pub positive: LuGreSet,
    /// Set used for v < 0.
    pub negative: LuGreSet,
}

/// Internal leakage of a pump, from its outlet back to suction.
#[derive(Debug, Clone, PartialEq)]
pub enum PumpLeakage {
    /// Laminar: q_leak = k·Δp [m³/(s·Pa)].
    Laminar(f64),
    /// Table of (Δp [Pa], q_leak [m³/s]) points, linear interpolation, sorted by Δp.
    Table(Vec<(f64, f64)>),
}

/// One fixed-displacement pump of the digital pump.
#[derive(Debug, Clone, PartialEq)]
pub struct Pump {
    /// Displacement D [m³/rev].
    pub displacement: f64,
    /// Internal leakage.
    pub leakage: PumpLeakage,
}

/// Where the pumps draw from (ball-valve configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PumpSuction {
    /// Suction at reservoir pressure p_T.
    Tank,
    /// Suction at atmosphere (0 Pa gauge).
    Atmosphere,
}

/// Digital pump: pumps on one shaft at constant speed.
#[derive(Debug, Clone, PartialEq)]
pub struct DigitalPump {
    /// The pumps P1..P3.
    pub pumps: Vec<Pump>,
    /// Shaft speed n [rev/s].
    pub speed: f64,
    /// Suction configuration.
    pub suction: PumpSuction,
}

/// Parameters of one on/off seat valve (MODEL.md §2, table of §6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeatValveParams {
    /// True for normally-open valves (pump valves): de-energised = open.
    pub normally_open: bool,
    /// Solenoid energise delay [s] (a pure delay of the command edge).
    pub t_sod: f64,
    /// Solenoid de-energise delay [s].
    pub t_scd: f64,
    /// Published energise motion time (pressure-based 10–90 %) [s]; used by the
    /// delay controller's defaults, not by the valve dynamics.
    pub t_sor: f64,
    /// Published de-energise motion time [s]; as `t_sor`.
    pub t_scr: f64,
    /// Discharge coefficient for flow port 1 → port 2.
    pub c_d12: f64,
    /// Discharge coefficient for flow port 2 → port 1.
    pub c_d21: f64,
    /// Seat diameter d [m].
    pub d: f64,
    /// Closing-element stroke x_vmax [m].
    pub x_vmax: f64,
    /// Area fraction f of the circumference opening [-].
    pub f: f64,
    /// Natural frequency of the energise motion ω_on [rad/s].
    pub omega_on: f64,
    /// Natural frequency of the de-energise motion ω_off [rad/s].
    pub omega_off: f64,
    /// Damping ratio of the closing element ζ_v [-].
    pub zeta: f64,
}

impl SeatValveParams {
    /// Maximum opening area A_v,max = π·d·x_vmax·f [m²].
    pub fn max_area(&self) -> f64 {
        std::f64::consts::PI * self.d * self.x_vmax * self.f
    }
    /// Equivalent flow coefficient k_v for a direction (`true` = 1→2) [m³/(s·Pa^0.5)].
    pub fn k_v(&self, forward: bool, density: f64) -> f64 {
        let cd = if forward { self.c_d12 } else { self.c_d21 };
        cd * self.max_area() * (2.0 / density).sqrt()
    }
}

/// Check-valve parameters (MODEL.md §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckValveParams {
    /// Flow coefficient k_ch [m³/(s·Pa^0.5)].
    pub k: f64,
    /// Cracking pressure [Pa].
    pub p_crack: f64,
    /// Pressure span from cracking to full opening [Pa] (assumption: 1 bar).
    pub p_span: f64,
    /// Lagged poppet (ω_ch [rad/s], ζ_ch [-]); `None` = static valve.
    pub dynamic: Option<(f64, f64)>,
}

/// Relief valve: q = k_r·max(p − p_set, 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReliefParams {
    /// Setting [Pa].
    pub p_set: f64,
    /// Gain [m³/(s·Pa)].
    pub k: f64,
}

/// Volumes of the non-chamber nodes (assumptions of MODEL.md §2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeVolumes {
    /// Each pump outlet node [m³].
    pub pump_outlet: f64,
    /// Pump line node S [m³].
    pub pump_line: f64,
}

/// Which edge of a valve's own flow path a delay applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Edge {
    /// The valve starts to pass flow (LCU: energise; pump valve: de-energise).
    Opening,
    /// The valve stops passing flow (LCU: de-energise; pump valve: energise).
    Closing,
}

/// Delays a unit's delay controller adds to its command edges [s].
/// `None` = the default of MODEL.md §4, computed from the valve timings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UnitDelays {
    /// Added to opening edges.
    pub opening: Option<f64>,
    /// Added to closing edges.
    pub closing: Option<f64>,
}

impl UnitDelays {
    /// A single delay on one edge, zero on the other (the form experiments use).
    pub fn on_edge(delay: f64, edge: Edge) -> UnitDelays {
        match edge {
            Edge::Opening => UnitDelays { opening: Some(delay), closing: Some(0.0) },
            Edge::Closing => UnitDelays { opening: Some(0.0), closing: Some(delay) },
        }
    }
}

/// Controller settings (MODEL.md §4).
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerParams {
    /// Sample period dT_s [s].
    pub period: f64,
    /// Proportional gain K_p [-].
    pub k_p: f64,
    /// Integral gain K_i [1/s].
    pub k_i: f64,
    /// Derivative gain K_d [s].
    pub k_d: f64,
    /// Position-error to velocity gain K_v [1/s].
    pub k_v: f64,
    /// Minimum time between selection changes dT_min [s]; `None` = default.
    pub dt_min: Option<f64>,
    /// Period of velocity-table recomputation dT_v [s]; `None` = static table.
    pub dt_v: Option<f64>,
    /// LCU delay controller.
    pub lcu_delay: UnitDelays,
    /// Pump-valve delay controller.
    pub pump_delay: UnitDelays,
}

/// Complete physical description of a DEHA rig in SI units.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Rig name.
    pub name: String,
    /// Fluid.
    pub fluid: Fluid,
    /// Cylinder geometry.
    pub cylinder: Cylinder,
    /// Moving mass [kg].
    pub mass: f64,
    /// Rod friction.
    pub friction: Friction,
    /// Digital pump.
    pub pump: DigitalPump,
    /// Seat valves, indexed by [`Valve::index`].
    pub valves: [SeatValveParams; 11],
    /// Pump check valves 1V7..1V9 (pump outlet → pump line).
    pub pump_check: CheckValveParams,
    /// Anti-cavitation check valves (tank → chamber).
    pub anticavitation_check: CheckValveParams,
    /// Relief valve on each pump outlet.
    pub relief: ReliefParams,
    /// Node volumes.
    pub volumes: NodeVolumes,
    /// Reservoir pressure p_T, gauge [Pa].
    pub tank_pressure: f64,
    /// Controller.
    pub controller: ControllerParams,
}

impl Rig {
    /// Parameters of one valve.
    pub fn valve(&self, v: Valve) -> &SeatValveParams {
        &self.valves[v.index()]
    }
    /// Forward resultant area A_rf = A_A + A_C.
    pub fn area_forward(&self) -> f64 {
        self.cylinder.areas[0] + self.cylinder.areas[2]
    }
    /// Backward resultant area A_rb = A_B + A_D.
    pub fn area_backward(&self) -> f64 {
        self.cylinder.areas[1] + self.cylinder.areas[3]
    }
    /// Theoretical flow of pump i (0-based) [m³/s].
    pub fn pump_flow(&self, i: usize) -> f64 {
        self.pump.pumps[i].displacement * self.pump.speed
    }
    /// Suction pressure of the pumps [Pa].
    pub fn suction_pressure(&self) -> f64 {
        match self.pump.suction {
            PumpSuction::Tank => self.tank_pressure,
            PumpSuction::Atmosphere => 0.0,
        }
    }
}

/// Entrained (undissolved) air in the oil, a property of a virtual rig only
/// ([`crate::components::entrained_air`] has the equations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EntrainedAir {
    /// Free-air volume fraction ε0 of the mixture at atmospheric pressure [-].
    pub fraction: f64,
    /// Polytropic exponent n of the air (1 isothermal, 1.4 adiabatic) [-].
    pub polytropic_exponent: f64,
    /// Atmospheric pressure p0, absolute [Pa]; gauge 0 Pa is this pressure.
    pub atmospheric_pressure: f64,
}

/// Kinematic flow ripple of the gear pumps, a property of a virtual rig only
/// ([`crate::components::flow_ripple`]).
#[derive(Debug, Clone, PartialEq)]
pub struct PumpRipple {
    /// Relative amplitude a of the delivery ripple (common to the pumps) [-].
    pub amplitude: f64,
    /// Number of teeth z (ripple at z × shaft frequency) [-].
    pub teeth: u32,
    /// Phase φ of each pump's ripple [rad], in pump order (missing pumps: 0).
    pub phases: Vec<f64>,
}

/// Friction that drifts as the oil warms over a run, a property of a virtual rig only
/// ([`crate::components::friction_drift`]): relative changes reached after a long
/// time, the same in both directions of motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionDrift {
    /// Final relative change d of the Coulomb force F_C [-].
    pub f_c: f64,
    /// Final relative change d of the breakaway force F_S [-].
    pub f_s: f64,
    /// Final relative change d of the viscous coefficient σ2 [-].
    pub sigma2: f64,
    /// Time constant τ of the warm-up [s].
    pub tau: f64,
    /// Time the virtual rig had already run when the circuit was built [s] (the drift
    /// is a function of the rig's time, not of one circuit's).
    pub elapsed_at_start: f64,
}

/// Effects a real bench has and the identification/validation model does not: part
/// of a virtual rig only (`[imperfections]` of a virtual-rig file, rigs/README.md),
/// never of a rig file. `Default` is none, and a circuit built with none is the model
/// exactly. (The transmitters' offsets and gain errors are the sensor models' part,
/// in the `daq` sim backend.)
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Imperfections {
    /// Entrained air: pressure-dependent bulk modulus in every node.
    pub entrained_air: Option<EntrainedAir>,
    /// Flow ripple of the fixed-displacement pumps.
    pub pump_ripple: Option<PumpRipple>,
    /// Friction drift as the oil warms.
    pub friction_drift: Option<FrictionDrift>,
    /// Backlash width b of each seat valve's area stroke [m], by [`Valve::index`];
    /// 0 = none ([`crate::components::valve_hysteresis`]).
    pub valve_hysteresis: [f64; 11],
}

impl Imperfections {
    /// True when no effect is present (the circuits are then the model exactly).
    pub fn is_none(&self) -> bool {
        *self == Imperfections::default()
    }
}

/// Servo valve of the SHA (MODEL.md §8): critically centred 4/3 spool, second-order
/// spool dynamics, one turbulent orifice per metering edge, internal leakage P → T.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoValveParams {
    /// Spool natural frequency ω [rad/s].
    pub omega: f64,
    /// Spool damping ratio ζ [-].
    pub zeta: f64,
    /// Rated flow at full stroke [m³/s].
    pub rated_flow: f64,
    /// Valve pressure drop of the rating, across both metering edges in series [Pa].
    pub rated_drop: f64,
    /// Internal leakage with the spool centred, at `leakage_drop` across the valve [m³/s].
    pub leakage_centre: f64,
    /// Internal leakage at full stroke (pilot stage), at `leakage_drop` [m³/s].
    pub leakage_stroke: f64,
    /// Valve pressure drop p_s − p_r of the leakage figures [Pa].
    pub leakage_drop: f64,
}

/// Volumetric-efficiency map η_v(Δp, U) of a variable-displacement pump: a table over
/// pump pressure rise and relative displacement, bilinear between the points.
#[derive(Debug, Clone, PartialEq)]
pub struct EfficiencyMap {
    /// Pressure rises Δp, increasing [Pa].
    pub pressures: Vec<f64>,
    /// Relative displacements U, increasing, in (0, 1] [-].
    pub displacements: Vec<f64>,
    /// η_v[i][j] at (pressures[i], displacements[j]), each in [0, 1].
    pub eta: Vec<Vec<f64>>,
}

/// Variable-displacement pump on a constant-speed motor (SHA `1P1`).
#[derive(Debug, Clone, PartialEq)]
pub struct VariablePumpParams {
    /// Maximum displacement D_pv [m³/rev].
    pub displacement: f64,
    /// Shaft speed n [rev/s].
    pub speed: f64,
    /// Natural frequency of the displacement lag [rad/s].
    pub omega: f64,
    /// Damping ratio of the displacement lag [-].
    pub zeta: f64,
    /// Volumetric efficiency map.
    pub efficiency: EfficiencyMap,
}

/// SHA controller (MODEL.md §8): spool `u = clamp(K_p·e/e_s + K_i·∫e dt/e_s, ±1)`,
/// displacement `U = min(slope·|e| + offset, 1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShaControllerParams {
    /// Sample period [s].
    pub period: f64,
    /// K_p [-].
    pub k_p: f64,
    /// K_i [1/s].
    pub k_i: f64,
    /// Error giving full spool stroke at K_p = 1, e_s [m] (0.05 m).
    pub error_scale: f64,
    /// Displacement law slope [1/m] (13.038).
    pub displacement_slope: f64,
    /// Displacement law offset [-] (0.3481).
    pub displacement_offset: f64,
    /// A pressure compensator instead of the displacement law (`None`: MODEL.md §8's
    /// law from the position error).
    pub compensator: Option<PressureCompensator>,
}

/// A pressure-compensated supply for the SHA (not MODEL.md §8's; the usual aircraft
/// supply): the displacement command `U = clamp((p_set − p_s)/band, 0, 1)` holds the
/// supply line near `p_set`, so the pump delivers what the circuit draws.
///
/// Why it exists: with §8's law the pump's flow depends only on the position error, so
/// flow the servo valves no longer leak goes through the relief instead — the input
/// energy cannot drop by the leakage. With a compensator it does, which is how the
/// servo-valve leakage's share of the input energy is checked independently.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PressureCompensator {
    /// Supply pressure held, p_set [Pa].
    pub pressure: f64,
    /// Proportional band: the drop below p_set that gives full displacement [Pa].
    pub band: f64,
}

/// The servo hydraulic actuator of MODEL.md §8.
#[derive(Debug, Clone, PartialEq)]
pub struct ShaRig {
    /// Rig name.
    pub name: String,
    /// Fluid.
    pub fluid: Fluid,
    /// Four-chamber cylinder (valve 1 drives A/B, valve 2 drives C/D).
    pub cylinder: Cylinder,
    /// Moving mass [kg].
    pub mass: f64,
    /// Rod friction.
    pub friction: Friction,
    /// Pump.
    pub pump: VariablePumpParams,
    /// Each of the two servo valves.
    pub servo: ServoValveParams,
    /// Supply relief valve `1V1`.
    pub relief: ReliefParams,
    /// Volume of the supply line node [m³].
    pub supply_volume: f64,
    /// Reservoir pressure p_r [Pa].
    pub tank_pressure: f64,
    /// Controller.
    pub controller: ShaControllerParams,
}

/// Two-chamber cylinder (EHA): A grows with x, B shrinks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwoChamberCylinder {
    /// Piston areas A_A, A_B [m²].
    pub areas: [f64; 2],
    /// Stroke l [m].
    pub stroke: f64,
    /// Dead volumes V0A, V0B [m³].
    pub dead_volumes: [f64; 2],
}

/// Fixed-displacement pump on a variable-speed motor (EHA).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorPumpParams {
    /// Displacement D_p [m³/rev].
    pub displacement: f64,
    /// Laminar leakage between the ports [m³/(s·Pa)].
    pub leakage: f64,
    /// Natural frequency of the speed lag [rad/s].
    pub omega: f64,
    /// Damping ratio of the speed lag [-].
    pub zeta: f64,
    /// Speed limit |n| ≤ n_max [rev/s].
    pub speed_limit: f64,
}

/// EHA controller: speed command `n = G·(K_p·e + K_i·∫e dt)`, limited to ±n_max.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EhaControllerParams {
    /// Sample period [s].
    pub period: f64,
    /// K_p [-].
    pub k_p: f64,
    /// K_i [1/s].
    pub k_i: f64,
    /// Speed per metre of error G [rev/(s·m)] (24000 rpm/m).
    pub speed_gain: f64,
}

/// The electro-hydrostatic actuator of MODEL.md §8.
#[derive(Debug, Clone, PartialEq)]
pub struct EhaRig {
    /// Rig name.
    pub name: String,
    /// Fluid.
    pub fluid: Fluid,
    /// Symmetric two-chamber cylinder.
    pub cylinder: TwoChamberCylinder,
    /// Moving mass [kg].
    pub mass: f64,
    /// Rod friction.
    pub friction: Friction,
    /// Pump and motor.
    pub pump: MotorPumpParams,
    /// Relief valve of each line (to the reservoir).
    pub relief: ReliefParams,
    /// Check valves `1S1`, `1S2` (reservoir → line).
    pub check: CheckValveParams,
    /// Reservoir pressure p_r [Pa].
    pub tank_pressure: f64,
    /// Controller.
    pub controller: EhaControllerParams,
}

pub mod reference {
    //! The documented UFSC bench (MODEL.md §6) built in code, for tests and the
    //! benchmark, which must not depend on the rig-file parser (`bench` depends on
    //! this crate, not the reverse). `rigs/ufsc-deha.toml` is the same rig as a file;
    //! a test in `bench` checks that the two agree.
    use super::*;

    /// LCU valve of the table of MODEL.md §6.
    pub fn lcu_valve() -> SeatValveParams {
        SeatValveParams {
            normally_open: false,
            t_sod: 0.010,
            t_scd: 0.009,
            t_sor: 0.004,
            t_scr: 0.004,
            c_d12: 0.64,
            c_d21: 0.69,
            d: 0.0063,
            x_vmax: 0.00045,
            f: 1.0,
            omega_on: 2000.0,
            omega_off: 2000.0,
            zeta: 1.0,
        }
    }

    /// Pump valve of the table of MODEL.md §6.
    pub fn pump_valve() -> SeatValveParams {
        SeatValveParams {
            normally_open: true,
            t_sod: 0.067,
            t_scd: 0.030,
            t_sor: 0.029,
            t_scr: 0.010,
            c_d12: 0.67,
            c_d21: 0.67,
            d: 0.0046,
            x_vmax: 0.001,
            f: 1.0,
            omega_on: 206.9,
            omega_off: 600.0,
            zeta: 1.0,
        }
    }

    /// The documented UFSC bench.
    pub fn ufsc() -> Rig {
        let lcu = lcu_valve();
        let pv = pump_valve();
        let valves = [lcu, lcu, lcu, lcu, lcu, lcu, lcu, lcu, pv, pv, pv];
        let lugre = |sigma2, f_s, f_c, v_s| LuGreSet { sigma0: 5e6, sigma1: 0.1, sigma2, f_s, f_c, v_s, alpha: 2.0 };
        Rig {
            name: "ufsc-deha".into(),
            fluid: Fluid { bulk_modulus: 1.3e9, density: 870.0, vapour_pressure: -1e5, laminar_transition: 2000.0 },
            cylinder: Cylinder {
                areas: [15.44e-4, 11.02e-4, 7.07e-4, 13.44e-4],
                stroke: 0.2,
                dead_volumes: [6.8e-5, 6.9e-5, 6.8e-5, 7.0e-5],
                leakage: [1e-16; 3],
            },
            mass: 27.0,
            friction: Friction {
                positive: lugre(1743.89, 798.96, 270.72, 0.05),
                negative: lugre(3195.67, 763.26, 124.67, 0.06),
            },
            pump: DigitalPump {
                pumps: [2.5e-6, 4.0e-6, 6.0e-6]
                    .iter()
                    .map(|&d| Pump { displacement: d, leakage: PumpLeakage::Laminar(0.0) })
                    .collect(),
                speed: 10.0,
                suction: PumpSuction::Tank,
            },
            valves,
            pump_check: CheckValveParams { k: 7.5e-7, p_crack: 2e5, p_span: 1e5, dynamic: None },
            anticavitation_check: CheckValveParams { k: 7.5e-7, p_crack: 0.2e5, p_span: 1e5, dynamic: None },
            relief: ReliefParams { p_set: 125e5, k: 1e-9 },
            volumes: NodeVolumes { pump_outlet: 2.0e-5, pump_line: 1.5e-4 },
            tank_pressure: 0.0,
            controller: ControllerParams {
                period: 0.001,
                k_p: 1.0,
                k_i: 0.0,
                k_d: 0.0,
                k_v: 2.75,
                dt_min: None,
                dt_v: None,
                lcu_delay: UnitDelays::default(),
                pump_delay: UnitDelays::default(),
            },
        }
    }

    /// η_v of the SHA pump's default map: what a constant laminar leakage `k` gives,
    /// `η_v = 1 − k·Δp/(U·D·n)`, clamped to [0, 1] (MODEL.md §8 assumption).
    pub fn constant_leak_map(k: f64, displacement: f64, speed: f64) -> EfficiencyMap {
        let pressures: Vec<f64> = [0.0, 50.0, 100.0, 150.0, 200.0, 250.0].iter().map(|b| b * 1e5).collect();
        let displacements = vec![0.1, 0.2, 0.35, 0.5, 0.75, 1.0];
        let eta = pressures
            .iter()
            .map(|&p| {
                displacements.iter().map(|&u| (1.0 - k * p / (u * displacement * speed)).clamp(0.0, 1.0)).collect()
            })
            .collect();
        EfficiencyMap { pressures, displacements, eta }
    }

    /// The SHA of MODEL.md §8 (assumptions as in `rigs/sha.toml`).
    pub fn sha() -> ShaRig {
        let u = ufsc();
        let a = 453.5e-6;
        let (d, n) = (6.15e-6, 20.0);
        ShaRig {
            name: "sha".into(),
            fluid: u.fluid.clone(),
            cylinder: Cylinder {
                areas: [a; 4],
                stroke: 0.2,
                dead_volumes: u.cylinder.dead_volumes,
                leakage: [1e-16; 3],
            },
            mass: u.mass,
            friction: u.friction,
            pump: VariablePumpParams {
                displacement: d,
                speed: n,
                omega: 209.43,
                zeta: 0.9,
                efficiency: constant_leak_map(4.9e-13, d, n),
            },
            servo: ServoValveParams {
                omega: 1047.2,
                zeta: 0.9,
                rated_flow: 10.0 / 60000.0,
                rated_drop: 70e5,
                leakage_centre: 1.8 / 60000.0,
                leakage_stroke: 0.8 / 60000.0,
                leakage_drop: 200e5,
            },
            relief: ReliefParams { p_set: 210e5, k: 1e-9 },
            supply_volume: 1.5e-4,
            tank_pressure: 10e5,
            controller: ShaControllerParams {
                period: 0.001,
                k_p: 1.0,
                k_i: 0.01,
                error_scale: 0.05,
                displacement_slope: 13.038,
                displacement_offset: 0.3481,
                compensator: None,
            },
        }
    }

    /// The EHA of MODEL.md §8 (assumptions as in `rigs/eha.toml`).
    pub fn eha() -> EhaRig {
        let u = ufsc();
        EhaRig {
            name: "eha".into(),
            fluid: u.fluid.clone(),
            cylinder: TwoChamberCylinder { areas: [9.07e-4; 2], stroke: 0.2, dead_volumes: [6.8e-5, 6.9e-5] },
            mass: u.mass,
            friction: u.friction,
            pump: MotorPumpParams {
                displacement: 6.15e-6,
                leakage: 13.44e-13,
                omega: 240.0,
                zeta: 0.9,
                speed_limit: 50.0,
            },
            relief: ReliefParams { p_set: 210e5, k: 1e-9 },
            check: u.anticavitation_check,
            tank_pressure: 10e5,
            controller: EhaControllerParams { period: 0.001, k_p: 1.2, k_i: 0.5, speed_gain: 400.0 },
        }
    }
}
