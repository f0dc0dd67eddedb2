//! The curvature (Hall-effect) sensor's calibration curve, shared by the simulator (forward),
//! the sensing service and the module firmware (inverse).

use core::fmt;

/// Raw Hall reading vs bend angle: `counts = zero + span·tanh(angle / scale)`.
///
/// A magnet moving away from the Hall chip saturates the reading at large
/// bends, hence tanh; the curve is strictly monotonic, so it inverts exactly
/// inside the ADC range.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct HallCalibration {
    /// Reading of a straight module [counts].
    pub zero_counts: f64,
    /// Asymptotic excursion from `zero_counts` [counts].
    pub span_counts: f64,
    /// Angle scale of the tanh [rad].
    pub scale_rad: f64,
    /// Largest ADC code (12 bit: 4095) [counts].
    pub adc_max_counts: f64,
}

/// A calibration parameter out of range.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HallError {
    pub name: &'static str,
    pub value: f64,
    pub why: &'static str,
}

impl fmt::Display for HallError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "parameter {} = {}: {}", self.name, self.value, self.why)
    }
}

impl core::error::Error for HallError {}

impl Default for HallCalibration {
    fn default() -> Self {
        Self {
            zero_counts: 2048.0,
            span_counts: 1800.0,
            scale_rad: 1.2,
            adc_max_counts: 4095.0,
        }
    }
}

impl HallCalibration {
    pub fn validate(&self) -> Result<(), HallError> {
        let bad = |name, value, why| Err(HallError { name, value, why });
        if !(self.adc_max_counts.is_finite() && self.adc_max_counts >= 1.0) {
            return bad(
                "sensors.hall.adc_max_counts",
                self.adc_max_counts,
                "must be >= 1",
            );
        }
        if !(self.span_counts.is_finite() && self.span_counts > 0.0) {
            return bad("sensors.hall.span_counts", self.span_counts, "must be > 0");
        }
        if !(self.scale_rad.is_finite() && self.scale_rad > 0.0) {
            return bad("sensors.hall.scale_rad", self.scale_rad, "must be > 0");
        }
        // The whole curve must fit the ADC so every code inverts to one angle.
        if !(self.zero_counts.is_finite()
            && self.zero_counts - self.span_counts >= 0.0
            && self.zero_counts + self.span_counts <= self.adc_max_counts)
        {
            return bad(
                "sensors.hall.zero_counts",
                self.zero_counts,
                "zero ± span must lie inside [0, adc_max_counts]",
            );
        }
        Ok(())
    }

    /// Ideal (unquantised) reading for a bend angle [rad] → [counts].
    pub fn counts_from_angle(&self, angle_rad: f64) -> f64 {
        self.zero_counts + self.span_counts * libm::tanh(angle_rad / self.scale_rad)
    }

    /// Inverse curve [counts] → [rad]; readings at or beyond the asymptotes
    /// map to the angle of the last representable fraction (finite, never NaN).
    pub fn angle_from_counts(&self, counts: f64) -> f64 {
        let x = if counts.is_finite() {
            (counts - self.zero_counts) / self.span_counts
        } else {
            0.0
        };
        let lim = 1.0 - 1e-9;
        self.scale_rad * libm::atanh(x.clamp(-lim, lim))
    }

    /// Reading as the ADC delivers it: rounded and clipped.
    pub fn quantise(&self, counts: f64) -> u16 {
        let c = if counts.is_finite() { counts } else { 0.0 };
        libm::round(c).clamp(0.0, self.adc_max_counts.min(f64::from(u16::MAX))) as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn round_trip(angle in -1.5f64..1.5) {
            let c = HallCalibration::default();
            let back = c.angle_from_counts(c.counts_from_angle(angle));
            prop_assert!((back - angle).abs() < 1e-9);
        }

        #[test]
        fn inverse_total(counts in proptest::num::f64::ANY) {
            let c = HallCalibration::default();
            prop_assert!(c.angle_from_counts(counts).is_finite());
        }

        #[test]
        fn quantised_resolution(angle in -1.0f64..1.0) {
            // One ADC code near the operating range is well under 5 mrad.
            let c = HallCalibration::default();
            let q = c.quantise(c.counts_from_angle(angle));
            prop_assert!((c.angle_from_counts(f64::from(q)) - angle).abs() < 5e-3);
        }
    }
}
