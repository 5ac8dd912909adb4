//! The battery (`[plant.battery]`): a pack of cells in series whose open-circuit voltage falls
//! with the charge drawn, an internal resistance that makes the terminal voltage sag under load,
//! and the ceiling that voltage puts on how fast the motors can turn.
//!
//! - Open-circuit voltage, linear in the state of charge `s = 1 − q/Q`:
//!   `E(s) = n (v_empty + (v_full − v_empty) s)`.
//! - The load: the rotors' shaft power `P = Σ k_m ω_i³` (the drag moment times the speed), drawn
//!   through the motors and ESCs at `efficiency` η, plus the avionics' constant current `I_a`.
//!   With the terminal voltage `V = E − R (I_m + I_a)` and `V I_m = P / η`, the motors' current
//!   is the smaller root of `R I_m² − (E − R I_a) I_m + P/η = 0`. Past the pack's largest power
//!   (`(E − R I_a)² / 4R`) it delivers that and says so.
//! - The ceiling: a motor's reachable speed is proportional to the voltage across it,
//!   `ω_top = k_v V` (`speed_per_volt_rad_s_per_v`; by default the motors' `speed_max_rad_s` at a
//!   full pack's open-circuit voltage).
//!
//! The charge is counted once per control period (its time scale is minutes); the voltage of
//! the period sets the next period's ceiling, so there is no algebraic loop.

use serde::{Deserialize, Serialize};

/// The pack (`[plant.battery]`). Defaults: a 4-cell (4S) 1300 mA·h LiPo of a 5-inch racing quad.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryParams {
    /// Cells in series. Default 4.
    pub cells: u32,
    /// `Q`, the capacity, mA·h. Default 1300.
    pub capacity_mah: f64,
    /// `R`, the pack's internal resistance, Ω. Default 0.024 (6 mΩ a cell).
    pub internal_resistance_ohm: f64,
    /// A cell's open-circuit voltage full, V. Default 4.2 (LiPo).
    pub cell_full_v: f64,
    /// A cell's open-circuit voltage empty, V. Default 3.3.
    pub cell_empty_v: f64,
    /// η, shaft power over electrical power (motors and ESCs). Default 0.75.
    pub efficiency: f64,
    /// `I_a`, what the avionics draw, A. Default 0.5.
    pub avionics_current_a: f64,
    /// The state of charge at the start, 0..1. Default 1.
    pub initial_charge: f64,
    /// `k_v`, reachable rotor speed per volt, rad/(s·V). Default: the motors' top speed at a
    /// full pack's open-circuit voltage.
    pub speed_per_volt_rad_s_per_v: Option<f64>,
}

impl Default for BatteryParams {
    fn default() -> Self {
        Self {
            cells: 4,
            capacity_mah: 1300.0,
            internal_resistance_ohm: 0.024,
            cell_full_v: 4.2,
            cell_empty_v: 3.3,
            efficiency: 0.75,
            avionics_current_a: 0.5,
            initial_charge: 1.0,
            speed_per_volt_rad_s_per_v: None,
        }
    }
}

/// The most cells in series a pack may have.
const MAX_CELLS: u32 = 24;

/// Coulombs in one mA·h.
const COULOMB_PER_MAH: f64 = 3.6;

impl BatteryParams {
    /// `Err((field, reason))` for a pack that cannot be.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !(1..=MAX_CELLS).contains(&self.cells) {
            return Err(("cells", format!("must lie in 1..={MAX_CELLS} (a pack in series), got {}", self.cells)));
        }
        for (field, v) in [
            ("capacity_mah", self.capacity_mah),
            ("cell_full_v", self.cell_full_v),
            ("efficiency", self.efficiency),
            // A pack without resistance would give any power, and an empty cell at 0 V none.
            ("internal_resistance_ohm", self.internal_resistance_ohm),
            ("cell_empty_v", self.cell_empty_v),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err((field, format!("must be positive, got {v}")));
            }
        }
        if !(self.avionics_current_a.is_finite() && self.avionics_current_a >= 0.0) {
            return Err((
                "avionics_current_a",
                format!("must be finite and not negative, got {}", self.avionics_current_a),
            ));
        }
        if self.cell_empty_v >= self.cell_full_v {
            return Err(("cell_empty_v", format!("must be below cell_full_v ({} V)", self.cell_full_v)));
        }
        if self.efficiency > 1.0 {
            return Err(("efficiency", format!("must be at most 1, got {}", self.efficiency)));
        }
        if !(0.0..=1.0).contains(&self.initial_charge) {
            return Err(("initial_charge", format!("must be in [0, 1], got {}", self.initial_charge)));
        }
        if let Some(k) = self.speed_per_volt_rad_s_per_v
            && !(k.is_finite() && k > 0.0)
        {
            return Err(("speed_per_volt_rad_s_per_v", format!("must be positive, got {k}")));
        }
        Ok(())
    }

    /// What the pack must do for the rotors it powers: a positive terminal voltage at the start
    /// (the avionics alone must not pull it to zero), and a speed ceiling there above the motors'
    /// lowest speed.
    pub fn check_against(&self, rotors: &crate::rotors::RotorsParams) -> Result<(), (&'static str, String)> {
        let start_v = self.open_circuit_v(self.initial_charge) - self.internal_resistance_ohm * self.avionics_current_a;
        if start_v <= 0.0 {
            return Err((
                "avionics_current_a",
                format!(
                    "{} A through {} ohm leaves the pack {start_v:.3} V at the start: the terminal voltage must stay positive",
                    self.avionics_current_a, self.internal_resistance_ohm
                ),
            ));
        }
        let k_v = self.speed_per_volt_rad_s_per_v.unwrap_or(rotors.speed_max_rad_s / self.open_circuit_v(1.0));
        let ceiling = k_v * start_v;
        if ceiling < rotors.speed_min_rad_s {
            return Err((
                "speed_per_volt_rad_s_per_v",
                format!(
                    "the pack lets the motors turn at most {ceiling:.1} rad/s at the start, below their speed_min_rad_s ({})",
                    rotors.speed_min_rad_s
                ),
            ));
        }
        Ok(())
    }

    /// `E`, the open-circuit voltage at state of charge `s`.
    pub fn open_circuit_v(&self, s: f64) -> f64 {
        f64::from(self.cells) * (self.cell_empty_v + (self.cell_full_v - self.cell_empty_v) * s)
    }
}

/// The pack's state: the charge drawn and what the last period's load did to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Battery {
    p: BatteryParams,
    /// `k_v` in use (resolved against the motors' top speed).
    speed_per_volt: f64,
    used_c: f64,
    terminal_v: f64,
    current_a: f64,
    /// The last draw asked for more power than the pack can give.
    overloaded: bool,
}

impl Battery {
    /// A pack at its initial charge, unloaded; `top_speed_rad_s` sets the default `k_v`.
    pub fn new(p: BatteryParams, top_speed_rad_s: f64) -> Self {
        let speed_per_volt = p.speed_per_volt_rad_s_per_v.unwrap_or(top_speed_rad_s / p.open_circuit_v(1.0));
        let used_c = (1.0 - p.initial_charge) * p.capacity_mah * COULOMB_PER_MAH;
        let mut b = Self { p, speed_per_volt, used_c, terminal_v: 0.0, current_a: 0.0, overloaded: false };
        b.terminal_v = p.open_circuit_v(b.charge()) - p.internal_resistance_ohm * p.avionics_current_a;
        b.current_a = p.avionics_current_a;
        b
    }

    /// The state of charge `s`, 0..1.
    pub fn charge(&self) -> f64 {
        (1.0 - self.used_c / (self.p.capacity_mah * COULOMB_PER_MAH)).max(0.0)
    }

    /// Whether the pack is empty.
    pub fn is_empty(&self) -> bool {
        self.charge() <= 0.0
    }

    /// The terminal voltage under the last period's load, V.
    pub fn terminal_v(&self) -> f64 {
        self.terminal_v
    }

    /// The current of the last period (motors and avionics), A.
    pub fn current_a(&self) -> f64 {
        self.current_a
    }

    /// The charge drawn so far, mA·h.
    pub fn used_mah(&self) -> f64 {
        self.used_c / COULOMB_PER_MAH
    }

    /// Whether the last period asked for more power than the pack has.
    pub fn overloaded(&self) -> bool {
        self.overloaded
    }

    /// The fastest the motors can turn on the present voltage, rad/s.
    pub fn speed_ceiling_rad_s(&self) -> f64 {
        self.speed_per_volt * self.terminal_v.max(0.0)
    }

    /// Draws `shaft_power_w` for `period_s`: the current, the sagged voltage, the charge.
    pub fn draw(&mut self, shaft_power_w: f64, period_s: f64) {
        let p = &self.p;
        let (r, i_a) = (p.internal_resistance_ohm, p.avionics_current_a);
        let e = p.open_circuit_v(self.charge()) - r * i_a;
        let load_w = shaft_power_w.max(0.0) / p.efficiency;
        let disc = e * e - 4.0 * r * load_w;
        self.overloaded = disc < 0.0;
        let i_m = if r == 0.0 {
            load_w / e
        } else if self.overloaded {
            e / (2.0 * r)
        } else {
            // The smaller root, written so that it does not cancel when R·P is small.
            2.0 * load_w / (e + disc.sqrt())
        };
        self.current_a = i_m + i_a;
        self.terminal_v = e - r * i_m;
        self.used_c += self.current_a * period_s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_voltage_sags_by_the_current_times_the_resistance_and_the_power_balances() {
        let p = BatteryParams::default();
        let mut b = Battery::new(p, 3000.0);
        // Unloaded but for the avionics: E − R I_a.
        assert!((b.terminal_v() - (16.8 - 0.024 * 0.5)).abs() < 1e-12);
        b.draw(300.0, 1e-3);
        let i_m = b.current_a() - 0.5;
        let e = p.open_circuit_v(1.0);
        // V = E − R I, and the motors get P/η at that voltage.
        assert!((b.terminal_v() - (e - 0.024 * b.current_a())).abs() < 1e-12);
        assert!((b.terminal_v() * i_m - 300.0 / 0.75).abs() < 1e-9, "{} W", b.terminal_v() * i_m);
        // 400 W at about 16.5 V: 24 A, a 0.6 V sag.
        assert!((b.terminal_v() - 16.21).abs() < 0.02, "{}", b.terminal_v());
        assert!(!b.overloaded());
        // The reachable speed follows the voltage.
        assert!((b.speed_ceiling_rad_s() - 3000.0 * b.terminal_v() / 16.8).abs() < 1e-9);
    }

    #[test]
    fn a_constant_current_discharges_linearly_to_the_empty_voltage() {
        // Avionics only (no shaft power): I = I_a exactly, so after t the charge drawn is I_a t and
        // the voltage E(1 − I_a t / Q) − R I_a, a straight line, counted exactly period by period.
        let p = BatteryParams { avionics_current_a: 13.0, capacity_mah: 1300.0, ..Default::default() };
        let mut b = Battery::new(p, 3000.0);
        let period_s = 0.01;
        for _ in 0..18_000 {
            b.draw(0.0, period_s);
        }
        let t = 180.0; // 13 A for 3 min: half of 1.3 A·h.
        assert!((b.used_mah() - 13.0 * t / 3.6).abs() < 1e-6, "{} mAh", b.used_mah());
        assert!((b.charge() - 0.5).abs() < 1e-9);
        b.draw(0.0, 0.0);
        assert!((b.terminal_v() - (p.open_circuit_v(0.5) - 0.024 * 13.0)).abs() < 1e-9);
        for _ in 0..18_000 {
            b.draw(0.0, period_s);
        }
        assert!(b.is_empty());
        b.draw(0.0, 0.0);
        assert!((b.terminal_v() - (4.0 * 3.3 - 0.024 * 13.0)).abs() < 1e-9);
    }

    #[test]
    fn past_its_largest_power_the_pack_gives_that_and_says_so() {
        let p = BatteryParams { avionics_current_a: 0.0, ..Default::default() };
        let mut b = Battery::new(p, 3000.0);
        let max_w = 16.8f64.powi(2) / (4.0 * 0.024);
        b.draw(0.9 * max_w * p.efficiency, 1e-3);
        assert!(!b.overloaded());
        b.draw(1.1 * max_w * p.efficiency, 1e-3);
        assert!(b.overloaded());
        // At the largest power the voltage is half the open-circuit one.
        assert!((b.terminal_v() - p.open_circuit_v(b.charge()) / 2.0).abs() < 1e-3);
    }

    #[test]
    fn bad_packs_name_their_field() {
        let bad = |p: BatteryParams| p.check().map_err(|(f, _)| f);
        assert_eq!(bad(BatteryParams { cells: 0, ..Default::default() }), Err("cells"));
        assert_eq!(bad(BatteryParams { cell_empty_v: 4.3, ..Default::default() }), Err("cell_empty_v"));
        assert_eq!(bad(BatteryParams { efficiency: 1.5, ..Default::default() }), Err("efficiency"));
        assert_eq!(bad(BatteryParams { initial_charge: -0.1, ..Default::default() }), Err("initial_charge"));
        assert!(BatteryParams::default().check().is_ok());
    }
}
