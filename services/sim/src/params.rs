//! Simulator parameters (`params/default.toml` documents the units).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::SimError;
use crate::sensors::HallCalibration;

/// Largest number of friction/mass points per module.
pub const MAX_POINTS_PER_MODULE: usize = 8;
/// Longest integration step [s].
pub const MAX_STEP_S: f64 = 1e-3;
/// Kilopascal per psi.
pub const KPA_PER_PSI: f64 = 6.894_757;
/// Shortest integration step [s].
pub const MIN_STEP_S: f64 = 1e-6;

/// Every simulator parameter. `Default` equals `params/default.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    pub body: BodyParams,
    pub friction: FrictionParams,
    pub actuator: ActuatorParams,
    pub variation: VariationParams,
    pub sensors: SensorParams,
    pub safety: SafetyParams,
    pub integrator: IntegratorParams,
}

/// Geometry and masses (the reference set of docs/algorithms.md#eq-2-4-dynamics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    /// Number of bending modules, 1..=8.
    pub modules: usize,
    /// Arc length of one bending module [m].
    pub module_arc_m: f64,
    /// Rigid connector between neighbouring modules [m].
    pub connector_m: f64,
    /// Rigid end cap at head and at tail [m].
    pub end_cap_m: f64,
    /// Mass of one bending module [kg].
    pub module_mass_kg: f64,
    /// Mass of one rigid piece (connector or end cap) [kg].
    pub rigid_mass_kg: f64,
    /// Mass/friction points per module (quadrature of the distributed friction).
    pub points_per_module: usize,
}

impl Default for BodyParams {
    fn default() -> Self {
        Self {
            modules: 4,
            module_arc_m: 0.10,
            connector_m: 0.03,
            end_cap_m: 0.04,
            module_mass_kg: 0.08,
            rigid_mass_kg: 0.04,
            points_per_module: 4,
        }
    }
}

/// Anisotropic Coulomb ground friction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrictionParams {
    /// Coefficient along the body (tangential) [-].
    pub mu_t: f64,
    /// Coefficient across the body (normal) [-].
    pub mu_n: f64,
    /// Regularisation speed: friction reaches full Coulomb level above ~this [m/s].
    pub v_reg_m_s: f64,
    /// Gravity [m/s²].
    pub gravity_m_s2: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            mu_t: 0.108,
            mu_n: 0.70,
            v_reg_m_s: 0.002,
            gravity_m_s2: 9.81,
        }
    }
}

/// Valves, chamber pressures and the bending response (Eq. 4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Static bend of a module with one chamber at the reference pressure and the other vented [rad].
    pub full_bend_rad: f64,
    /// Slow time constant τ1 of the second-order bending response, Eq. 4 [s].
    pub tau1_s: f64,
    /// Fast time constant τ2 of Eq. 4 [s].
    pub tau2_s: f64,
    /// Chamber fill rate with the valve open at full supply flow [1/s]
    /// (dp/dt = rate·(p_supply − p)).
    pub fill_rate_hz: f64,
    /// Chamber vent rate with the valve closed [1/s] (dp/dt = −rate·p).
    pub vent_rate_hz: f64,
    /// Regulated supply pressure [kPa gauge] (19 psi ≈ 131 kPa).
    pub supply_pressure_kpa: f64,
    /// Pressure at which `full_bend_rad` was measured [kPa gauge].
    pub reference_pressure_kpa: f64,
    /// Supply flow at start-up as a fraction of full flow [-].
    pub supply_initial_flow: f64,
    /// Time constant of the supply flow rising to full after the first command [s].
    pub supply_rise_s: f64,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            full_bend_rad: 0.81,
            tau1_s: 0.12,
            tau2_s: 0.02,
            fill_rate_hz: 30.0,
            vent_rate_hz: 40.0,
            supply_pressure_kpa: 131.0,
            reference_pressure_kpa: 131.0,
            supply_initial_flow: 0.1,
            supply_rise_s: 2.0,
        }
    }
}

/// Fabrication spread, drawn per module and chamber from the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VariationParams {
    /// Relative spread of a chamber's bending gain, uniform ± [-].
    pub chamber_gain: f64,
    /// Relative spread of a chamber's fill and vent rate, uniform ± [-].
    pub flow_rate: f64,
    /// Valve delay of a chamber, uniform in [0, this] [s] (≤ 0.05).
    pub valve_delay_s: f64,
}

impl Default for VariationParams {
    fn default() -> Self {
        Self {
            chamber_gain: 0.15,
            flow_rate: 0.15,
            valve_delay_s: 0.01,
        }
    }
}

impl VariationParams {
    /// No spread: an ideal snake.
    pub fn none() -> Self {
        Self {
            chamber_gain: 0.0,
            flow_rate: 0.0,
            valve_delay_s: 0.0,
        }
    }
}

/// Curvature sensors and motion capture.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Gaussian noise on the sensed bend angle, 1σ [rad].
    pub angle_noise_rad: f64,
    /// Gaussian noise per motion-capture marker coordinate, 1σ [m].
    pub marker_noise_m: f64,
    /// Hall-sensor curve raw counts ↔ bend angle.
    pub hall: HallCalibration,
    /// Robot telemetry rate the service should emit at [Hz].
    pub telemetry_rate_hz: f64,
    /// Motion-capture frame rate [Hz].
    pub mocap_rate_hz: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            angle_noise_rad: 0.005,
            marker_noise_m: 0.0005,
            hall: HallCalibration::default(),
            telemetry_rate_hz: 60.0,
            mocap_rate_hz: 120.0,
        }
    }
}

/// Safety behaviour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetyParams {
    /// Dead man: without a valid command for this long every chamber vents [s].
    pub deadman_s: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        Self { deadman_s: 0.25 }
    }
}

/// Implicit body solver.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntegratorParams {
    /// Newton iterations per step at most.
    pub max_newton_iterations: usize,
    /// Newton stops when the velocity update is below this [m/s].
    pub tolerance_m_s: f64,
}

impl Default for IntegratorParams {
    fn default() -> Self {
        Self {
            max_newton_iterations: 8,
            tolerance_m_s: 1e-5,
        }
    }
}

fn check(name: &'static str, value: f64, ok: bool, why: &'static str) -> Result<(), SimError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(SimError::Param { name, value, why })
    }
}

impl SimParams {
    /// Parses TOML and validates.
    pub fn from_toml_str(text: &str) -> Result<Self, SimError> {
        let p: Self = toml::from_str(text)?;
        p.validate()?;
        Ok(p)
    }

    /// Reads a TOML file and validates.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, SimError> {
        Self::from_toml_str(&srs_msgs::files::read_input(
            path.as_ref(),
            "sim parameter",
        )?)
    }

    /// Defaults without fabrication spread: the ideal, symmetric snake.
    pub fn ideal() -> Self {
        Self {
            variation: VariationParams::none(),
            ..Self::default()
        }
    }

    /// Sets the fabrication spread from a scenario's `[variation]` table.
    pub fn with_variation(mut self, chamber_gain: f64, flow_rate: f64) -> Self {
        self.variation.chamber_gain = chamber_gain;
        self.variation.flow_rate = flow_rate;
        self
    }

    /// Sets the regulated supply pressure from a scenario's `supply_psi`.
    pub fn with_supply_psi(mut self, psi: f64) -> Self {
        self.actuator.supply_pressure_kpa = psi * KPA_PER_PSI;
        self
    }

    /// Refuses NaN, negative masses, non-positive lengths and the like.
    pub fn validate(&self) -> Result<(), SimError> {
        let b = &self.body;
        let n = b.modules as f64;
        check(
            "body.modules",
            n,
            (1..=srs_control::MAX_MODULES).contains(&b.modules),
            "must be 1..=8",
        )?;
        check(
            "body.points_per_module",
            b.points_per_module as f64,
            (1..=MAX_POINTS_PER_MODULE).contains(&b.points_per_module),
            "must be 1..=8",
        )?;
        check(
            "body.module_arc_m",
            b.module_arc_m,
            b.module_arc_m > 0.0,
            "must be > 0",
        )?;
        check(
            "body.connector_m",
            b.connector_m,
            b.connector_m >= 0.0,
            "must be >= 0",
        )?;
        check(
            "body.end_cap_m",
            b.end_cap_m,
            b.end_cap_m >= 0.0,
            "must be >= 0",
        )?;
        check(
            "body.module_mass_kg",
            b.module_mass_kg,
            b.module_mass_kg > 0.0,
            "must be > 0",
        )?;
        check(
            "body.rigid_mass_kg",
            b.rigid_mass_kg,
            b.rigid_mass_kg >= 0.0,
            "must be >= 0",
        )?;
        let f = &self.friction;
        check("friction.mu_t", f.mu_t, f.mu_t >= 0.0, "must be >= 0")?;
        check("friction.mu_n", f.mu_n, f.mu_n >= 0.0, "must be >= 0")?;
        check(
            "friction.v_reg_m_s",
            f.v_reg_m_s,
            f.v_reg_m_s > 0.0,
            "must be > 0",
        )?;
        check(
            "friction.gravity_m_s2",
            f.gravity_m_s2,
            f.gravity_m_s2 >= 0.0,
            "must be >= 0",
        )?;
        let a = &self.actuator;
        check(
            "actuator.full_bend_rad",
            a.full_bend_rad,
            a.full_bend_rad >= 0.0 && a.full_bend_rad < 3.0,
            "must be in [0, 3)",
        )?;
        check("actuator.tau1_s", a.tau1_s, a.tau1_s > 0.0, "must be > 0")?;
        check("actuator.tau2_s", a.tau2_s, a.tau2_s > 0.0, "must be > 0")?;
        check(
            "actuator.fill_rate_hz",
            a.fill_rate_hz,
            a.fill_rate_hz >= 0.0,
            "must be >= 0",
        )?;
        check(
            "actuator.vent_rate_hz",
            a.vent_rate_hz,
            a.vent_rate_hz >= 0.0,
            "must be >= 0",
        )?;
        check(
            "actuator.supply_pressure_kpa",
            a.supply_pressure_kpa,
            a.supply_pressure_kpa >= 0.0,
            "must be >= 0",
        )?;
        check(
            "actuator.reference_pressure_kpa",
            a.reference_pressure_kpa,
            a.reference_pressure_kpa > 0.0,
            "must be > 0",
        )?;
        check(
            "actuator.supply_initial_flow",
            a.supply_initial_flow,
            (0.0..=1.0).contains(&a.supply_initial_flow),
            "must be in [0, 1]",
        )?;
        check(
            "actuator.supply_rise_s",
            a.supply_rise_s,
            a.supply_rise_s >= 0.0,
            "must be >= 0",
        )?;
        // The bend must stay below a half turn per module at any pressure the supply gives.
        check(
            "actuator.supply_pressure_kpa",
            a.supply_pressure_kpa,
            a.full_bend_rad * a.supply_pressure_kpa / a.reference_pressure_kpa * 1.5 < 3.0,
            "bend at supply pressure too large",
        )?;
        let v = &self.variation;
        check(
            "variation.chamber_gain",
            v.chamber_gain,
            (0.0..=0.9).contains(&v.chamber_gain),
            "must be in [0, 0.9]",
        )?;
        check(
            "variation.flow_rate",
            v.flow_rate,
            (0.0..=0.9).contains(&v.flow_rate),
            "must be in [0, 0.9]",
        )?;
        check(
            "variation.valve_delay_s",
            v.valve_delay_s,
            (0.0..=0.05).contains(&v.valve_delay_s),
            "must be in [0, 0.05]",
        )?;
        let s = &self.sensors;
        check(
            "sensors.angle_noise_rad",
            s.angle_noise_rad,
            s.angle_noise_rad >= 0.0,
            "must be >= 0",
        )?;
        check(
            "sensors.marker_noise_m",
            s.marker_noise_m,
            s.marker_noise_m >= 0.0,
            "must be >= 0",
        )?;
        check(
            "sensors.telemetry_rate_hz",
            s.telemetry_rate_hz,
            s.telemetry_rate_hz > 0.0,
            "must be > 0",
        )?;
        check(
            "sensors.mocap_rate_hz",
            s.mocap_rate_hz,
            s.mocap_rate_hz > 0.0,
            "must be > 0",
        )?;
        s.hall.validate().map_err(|e| SimError::Param {
            name: e.name,
            value: e.value,
            why: e.why,
        })?;
        check(
            "safety.deadman_s",
            self.safety.deadman_s,
            self.safety.deadman_s > 0.0,
            "must be > 0",
        )?;
        let i = &self.integrator;
        check(
            "integrator.max_newton_iterations",
            i.max_newton_iterations as f64,
            (1..=50).contains(&i.max_newton_iterations),
            "must be 1..=50",
        )?;
        check(
            "integrator.tolerance_m_s",
            i.tolerance_m_s,
            i.tolerance_m_s > 0.0,
            "must be > 0",
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_toml_matches_default() {
        let text = include_str!("../params/default.toml");
        let p = SimParams::from_toml_str(text).unwrap();
        assert_eq!(p, SimParams::default());
    }

    #[test]
    fn scenario_overrides() {
        let p = SimParams::default()
            .with_variation(0.15, 0.15)
            .with_supply_psi(19.0);
        assert!((p.actuator.supply_pressure_kpa - 131.0).abs() < 0.1);
        assert!(p.validate().is_ok());
        assert!(
            SimParams::default()
                .with_supply_psi(f64::NAN)
                .validate()
                .is_err()
        );
    }

    #[test]
    fn rejects_bad_values() {
        let mut p = SimParams::default();
        p.body.module_mass_kg = -0.1;
        assert!(matches!(
            p.validate(),
            Err(SimError::Param {
                name: "body.module_mass_kg",
                ..
            })
        ));
        let mut p = SimParams::default();
        p.friction.mu_n = f64::NAN;
        assert!(p.validate().is_err());
        let mut p = SimParams::default();
        p.body.modules = 9;
        assert!(p.validate().is_err());
        let mut p = SimParams::default();
        p.actuator.tau1_s = 0.0;
        assert!(p.validate().is_err());
        assert!(SimParams::from_toml_str("[body]\nmodules = 4\n").is_err());
        assert!(SimParams::from_toml_str("nonsense = ").is_err());
    }
}
