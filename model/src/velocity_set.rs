//! The velocity set of a digital actuator (MODEL.md §3): every chamber combination
//! times every pump combination, plus stop, with its equivalent area, supply flow and
//! the valves it opens.

use crate::rig::{Chamber, Rig, Valve};

/// Chamber combination (connection mode) of a four-chamber cylinder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ChamberMode {
    /// Forward, A and C supplied, B and D to tank.
    F0,
    /// Forward, B regenerates (connected to the pump line).
    FB,
    /// Forward, D regenerates.
    FD,
    /// Backward, B and D supplied, A and C to tank.
    B0,
    /// Backward, A regenerates.
    BA,
    /// Backward, C regenerates.
    BC,
    /// Cylinder locked, all pumps to tank.
    Stop,
}

impl ChamberMode {
    /// The six moving modes.
    pub const MOVING: [ChamberMode; 6] =
        [ChamberMode::F0, ChamberMode::FB, ChamberMode::FD, ChamberMode::B0, ChamberMode::BA, ChamberMode::BC];

    /// Every mode, the six moving ones then stop (FORMAT.md order).
    pub const ALL: [ChamberMode; 7] = [
        ChamberMode::F0,
        ChamberMode::FB,
        ChamberMode::FD,
        ChamberMode::B0,
        ChamberMode::BA,
        ChamberMode::BC,
        ChamberMode::Stop,
    ];

    /// Name as in recordings (`"F0"` … `"stop"`).
    pub fn name(self) -> &'static str {
        match self {
            ChamberMode::F0 => "F0",
            ChamberMode::FB => "FB",
            ChamberMode::FD => "FD",
            ChamberMode::B0 => "B0",
            ChamberMode::BA => "BA",
            ChamberMode::BC => "BC",
            ChamberMode::Stop => "stop",
        }
    }

    /// Parse a recording name.
    pub fn from_name(s: &str) -> Option<ChamberMode> {
        ChamberMode::ALL.into_iter().find(|m| m.name() == s)
    }

    /// +1 forward, −1 backward, 0 stop.
    pub fn direction(self) -> f64 {
        match self {
            ChamberMode::F0 | ChamberMode::FB | ChamberMode::FD => 1.0,
            ChamberMode::B0 | ChamberMode::BA | ChamberMode::BC => -1.0,
            ChamberMode::Stop => 0.0,
        }
    }

    /// Chambers connected to the pump line (supplied or regenerating).
    pub fn pump_line_chambers(self) -> &'static [Chamber] {
        use Chamber::*;
        match self {
            ChamberMode::F0 => &[A, C],
            ChamberMode::FB => &[A, C, B],
            ChamberMode::FD => &[A, C, D],
            ChamberMode::B0 => &[B, D],
            ChamberMode::BA => &[B, D, A],
            ChamberMode::BC => &[B, D, C],
            ChamberMode::Stop => &[],
        }
    }

    /// Chambers connected to the reservoir.
    pub fn tank_chambers(self) -> &'static [Chamber] {
        use Chamber::*;
        match self {
            ChamberMode::F0 => &[B, D],
            ChamberMode::FB => &[D],
            ChamberMode::FD => &[B],
            ChamberMode::B0 => &[A, C],
            ChamberMode::BA => &[C],
            ChamberMode::BC => &[A],
            ChamberMode::Stop => &[],
        }
    }

    /// The regenerating chamber, if any.
    pub fn regenerating(self) -> Option<Chamber> {
        match self {
            ChamberMode::FB => Some(Chamber::B),
            ChamberMode::FD => Some(Chamber::D),
            ChamberMode::BA => Some(Chamber::A),
            ChamberMode::BC => Some(Chamber::C),
            _ => None,
        }
    }

    /// Open LCU valves (MODEL.md §3 table).
    pub fn open_lcu_valves(self) -> Vec<Valve> {
        let mut v: Vec<Valve> = self.pump_line_chambers().iter().map(|&c| Valve::supply(c)).collect();
        v.extend(self.tank_chambers().iter().map(|&c| Valve::ret(c)));
        v
    }

    /// Equivalent (signed-free) area A_e of the mode [m²]; 0 for stop.
    pub fn equivalent_area(self, rig: &Rig) -> f64 {
        self.equivalent_area_of(&rig.cylinder.areas)
    }

    /// Equivalent area of the mode for chamber areas `[A_A, A_B, A_C, A_D]` [m²]; 0
    /// for stop. The rig-free form, so a design study can evaluate candidate
    /// cylinders with the same arithmetic the bench's velocity set uses.
    pub fn equivalent_area_of(self, areas: &[f64; 4]) -> f64 {
        let a = |c: Chamber| areas[c as usize];
        let forward = a(Chamber::A) + a(Chamber::C);
        let backward = a(Chamber::B) + a(Chamber::D);
        match self {
            ChamberMode::F0 => forward,
            ChamberMode::FB => forward - a(Chamber::B),
            ChamberMode::FD => forward - a(Chamber::D),
            ChamberMode::B0 => backward,
            ChamberMode::BA => backward - a(Chamber::A),
            ChamberMode::BC => backward - a(Chamber::C),
            ChamberMode::Stop => 0.0,
        }
    }

    /// Regenerating area A_g [m²] (0 if none).
    pub fn regenerating_area(self, rig: &Rig) -> f64 {
        self.regenerating_area_of(&rig.cylinder.areas)
    }

    /// Regenerating area A_g [m²] for chamber areas `[A_A, A_B, A_C, A_D]` (0 if none).
    pub fn regenerating_area_of(self, areas: &[f64; 4]) -> f64 {
        self.regenerating().map_or(0.0, |c| areas[c as usize])
    }

    /// Area of the chambers this mode connects to the reservoir [m²] (0 for stop),
    /// for chamber areas `[A_A, A_B, A_C, A_D]`: the area the tank pressure pushes
    /// against in the working-pressure balance of MODEL.md §3.
    pub fn tank_area_of(self, areas: &[f64; 4]) -> f64 {
        self.tank_chambers().iter().map(|&c| areas[c as usize]).sum()
    }
}

/// One entry of the velocity set.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityEntry {
    /// Position in the sorted set (0-based), the `index` of recordings.
    pub index: usize,
    /// Chamber combination.
    pub chamber_mode: ChamberMode,
    /// Bit i set = pump i (0-based) delivers to the system.
    pub pumps: u8,
    /// Equivalent area A_e [m²].
    pub area: f64,
    /// Supply flow q_S [m³/s].
    pub flow: f64,
    /// Velocity v = ±q_S/A_e [m/s].
    pub velocity: f64,
}

impl VelocityEntry {
    /// Pump label as in recordings: `"P1+P3"`, `""` for none.
    pub fn pump_label(&self) -> String {
        pump_label(self.pumps)
    }

    /// Commanded state of all eleven valves (`deha.Command` order; 1 = energised).
    pub fn valve_commands(&self) -> [bool; 11] {
        let mut cmd = [false; 11];
        let m = self.chamber_mode;
        for &c in m.pump_line_chambers() {
            cmd[Valve::supply(c).index()] = true;
        }
        for &c in m.tank_chambers() {
            cmd[Valve::ret(c).index()] = true;
        }
        for (i, v) in Valve::PUMP.into_iter().enumerate() {
            // Pump valves are normally open: energised = that pump's flow to system.
            cmd[v.index()] = self.pumps & (1 << i) != 0;
        }
        cmd
    }

    /// True for the stop entry.
    pub fn is_stop(&self) -> bool {
        self.chamber_mode == ChamberMode::Stop
    }
}

/// Pump label for a bitmask (`"P1+P3"`).
pub fn pump_label(mask: u8) -> String {
    (0..8).filter(|i| mask & (1 << i) != 0).map(|i| format!("P{}", i + 1)).collect::<Vec<_>>().join("+")
}

/// The discrete velocities of a rig, sorted by velocity.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocitySet {
    /// Entries sorted by velocity (ties: smaller regenerating area first).
    pub entries: Vec<VelocityEntry>,
}

impl VelocitySet {
    /// Velocity set from nominal pump flows D_i·n.
    pub fn from_rig(rig: &Rig) -> VelocitySet {
        let flows: Vec<f64> = (0..rig.pump.pumps.len()).map(|i| rig.pump_flow(i)).collect();
        Self::with_pump_flows(rig, &flows)
    }

    /// Velocity set from given pump flows (e.g. measured, for dT_v recomputation).
    pub fn with_pump_flows(rig: &Rig, flows: &[f64]) -> VelocitySet {
        let mut entries = Vec::with_capacity(velocity_count(4, flows.len() as u32) as usize);
        fill_sorted_entries(&rig.cylinder.areas, flows, &mut entries);
        VelocitySet { entries }
    }

    /// Number of entries (43 for the UFSC bench).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if empty (never for a valid rig).
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Index of the stop entry.
    pub fn stop_index(&self) -> usize {
        self.entries.iter().position(|e| e.is_stop()).expect("stop entry exists")
    }
}

/// The velocity set of chamber areas `[A_A, A_B, A_C, A_D]` and pump flows q_i
/// [m³/s], sorted by velocity (ties: smaller regenerating area first, then generation
/// order: mode, then pump mask), written into `out`.
///
/// This is the one implementation of the velocity set: [`VelocitySet::from_rig`] and
/// [`VelocitySet::with_pump_flows`] call it, and so does a design study evaluating
/// thousands of candidate actuators. `out` is cleared and refilled; once it has the
/// capacity of one set, no call allocates (the sort is in place).
pub fn fill_sorted_entries(areas: &[f64; 4], flows: &[f64], out: &mut Vec<VelocityEntry>) {
    let n_p = flows.len();
    out.clear();
    for mode in ChamberMode::MOVING {
        let area = mode.equivalent_area_of(areas);
        for mask in 1u8..(1 << n_p) {
            let q: f64 = (0..n_p).filter(|i| mask & (1 << i) != 0).map(|i| flows[i]).sum();
            out.push(VelocityEntry {
                // Generation order until sorted: the last tie-breaker, so the in-place
                // unstable sort gives the order a stable sort would.
                index: out.len(),
                chamber_mode: mode,
                pumps: mask,
                area,
                flow: q,
                velocity: mode.direction() * q / area,
            });
        }
    }
    out.push(VelocityEntry {
        index: out.len(),
        chamber_mode: ChamberMode::Stop,
        pumps: 0,
        area: 0.0,
        flow: 0.0,
        velocity: 0.0,
    });
    out.sort_unstable_by(|a, b| {
        a.velocity
            .total_cmp(&b.velocity)
            .then(a.chamber_mode.regenerating_area_of(areas).total_cmp(&b.chamber_mode.regenerating_area_of(areas)))
            .then(a.index.cmp(&b.index))
    });
    for (i, e) in out.iter_mut().enumerate() {
        e.index = i;
    }
}

/// Number of chamber combinations n_cc for a cylinder with `n` (even) chambers (MODEL.md §3).
pub fn chamber_combinations(n: u32) -> u64 {
    assert!(n >= 2 && n.is_multiple_of(2), "chamber count must be even and ≥ 2");
    let h = n / 2;
    if n == 2 {
        binomial(h, 1) + 1
    } else {
        2 * ((1..h).map(|i| binomial(h, i)).sum::<u64>() + 1)
    }
}

/// Number of pump combinations n_cp = Σ_{i=1}^{p} C(p, i).
pub fn pump_combinations(p: u32) -> u64 {
    (1..=p).map(|i| binomial(p, i)).sum()
}

/// Number of discrete velocities n_v = n_cc·n_cp + 1.
pub fn velocity_count(chambers: u32, pumps: u32) -> u64 {
    chamber_combinations(chambers) * pump_combinations(pumps) + 1
}

fn binomial(n: u32, k: u32) -> u64 {
    (0..k as u64).fold(1u64, |acc, i| acc * (n as u64 - i) / (i + 1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::reference::ufsc;

    #[test]
    fn counting_formulas() {
        assert_eq!(chamber_combinations(4), 6);
        assert_eq!(pump_combinations(3), 7);
        assert_eq!(velocity_count(4, 3), 43);
        assert_eq!(chamber_combinations(2), 2);
        // Six chambers: C(3,1)+C(3,2)+1 = 7, times 2.
        assert_eq!(chamber_combinations(6), 14);
    }

    #[test]
    fn ufsc_set_has_43_sorted_entries_and_documented_max_velocity() {
        let rig = ufsc();
        let set = VelocitySet::from_rig(&rig);
        assert_eq!(set.len() as u64, velocity_count(4, 3));
        assert!(set.entries.windows(2).all(|w| w[0].velocity <= w[1].velocity));
        let max = set.entries.last().unwrap();
        // MODEL.md §6: max 0.137 m/s with area 9.07 cm² (FB: 22.51 − 11.02 = 11.49?
        // no: FD 22.51 − 13.44 = 9.07 cm²), all pumps: 12.5 cm³/rev · 10 rev/s.
        assert_eq!(max.chamber_mode, ChamberMode::FD);
        assert!((max.area - 9.07e-4).abs() < 1e-9);
        assert!((max.velocity - 0.1378).abs() < 1e-3, "{}", max.velocity);
        assert!(set.entries[set.stop_index()].velocity == 0.0);
        // 21 backward, stop, 21 forward.
        assert_eq!(set.stop_index(), 21);
    }

    /// The former implementation (stable sort over freshly built entries), kept in the
    /// test to pin the shared one to it bit for bit.
    fn reference_set(rig: &Rig, flows: &[f64]) -> Vec<VelocityEntry> {
        let n_p = flows.len();
        let mut entries = Vec::new();
        for mode in ChamberMode::MOVING {
            let area = mode.equivalent_area(rig);
            for mask in 1u8..(1 << n_p) {
                let q: f64 = (0..n_p).filter(|i| mask & (1 << i) != 0).map(|i| flows[i]).sum();
                let velocity = mode.direction() * q / area;
                entries.push(VelocityEntry { index: 0, chamber_mode: mode, pumps: mask, area, flow: q, velocity });
            }
        }
        entries.push(VelocityEntry {
            index: 0,
            chamber_mode: ChamberMode::Stop,
            pumps: 0,
            area: 0.0,
            flow: 0.0,
            velocity: 0.0,
        });
        entries.sort_by(|a, b| {
            a.velocity
                .total_cmp(&b.velocity)
                .then(a.chamber_mode.regenerating_area(rig).total_cmp(&b.chamber_mode.regenerating_area(rig)))
        });
        for (i, e) in entries.iter_mut().enumerate() {
            e.index = i;
        }
        entries
    }

    #[test]
    fn shared_implementation_matches_the_former_one_bit_for_bit() {
        let mut rig = ufsc();
        let flows: Vec<f64> = (0..3).map(|i| rig.pump_flow(i)).collect();
        assert_eq!(VelocitySet::from_rig(&rig).entries, reference_set(&rig, &flows));
        // Ties everywhere: equal pumps and A_B = A_D (FB and FD coincide).
        rig.cylinder.areas = [15e-4, 11e-4, 7e-4, 11e-4];
        let flows = [1e-5, 1e-5, 2e-5];
        assert_eq!(VelocitySet::with_pump_flows(&rig, &flows).entries, reference_set(&rig, &flows));
        let mut out = Vec::new();
        fill_sorted_entries(&rig.cylinder.areas, &flows, &mut out);
        let cap = out.capacity();
        fill_sorted_entries(&rig.cylinder.areas, &flows, &mut out);
        assert_eq!(out.capacity(), cap, "refilling reuses the buffer");
        assert_eq!(out, reference_set(&rig, &flows));
    }

    #[test]
    fn tank_area_is_the_return_chambers() {
        let a = [15.44e-4, 11.02e-4, 7.07e-4, 13.44e-4];
        assert_eq!(ChamberMode::F0.tank_area_of(&a), a[1] + a[3]);
        assert_eq!(ChamberMode::FB.tank_area_of(&a), a[3]);
        assert_eq!(ChamberMode::BC.tank_area_of(&a), a[0]);
        assert_eq!(ChamberMode::Stop.tank_area_of(&a), 0.0);
    }

    #[test]
    fn valve_commands_follow_the_table() {
        let rig = ufsc();
        let set = VelocitySet::from_rig(&rig);
        for e in &set.entries {
            let cmd = e.valve_commands();
            for ch in Chamber::ALL {
                assert!(!(cmd[Valve::supply(ch).index()] && cmd[Valve::ret(ch).index()]));
            }
            let lcu_open = Valve::LCU.iter().filter(|v| cmd[v.index()]).count();
            assert_eq!(lcu_open, if e.is_stop() { 0 } else { 4 });
        }
    }
}
