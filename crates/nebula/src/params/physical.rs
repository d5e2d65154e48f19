//! The physical emission model's parameters: the cube's size, the gas density, the stars' photon
//! rates, the temperature and the age, with the atomic data they need (cgs units throughout).

use crate::error::{Error, Result};

/// Centimetres in a parsec (IAU 2015 Resolution B2: 648000/π au, 1 au = 1.495978707e13 cm).
pub const PARSEC_CM: f64 = 3.085_677_581_491_367e18;
/// Seconds in a megayear (Julian years of 365.25 days).
pub const MEGAYEAR_S: f64 = 3.155_76e13;
/// Hydrogen's photoionization cross-section at its threshold, 13.6 eV, in cm² (Osterbrock &
/// Ferland 2006, "Astrophysics of Gaseous Nebulae", §2.1; the value of Iliev et al. 2006, RT06).
pub const HYDROGEN_CROSS_SECTION: f64 = 6.3e-18;

/// Case-B recombination coefficient of hydrogen at temperature `kelvin`, in cm³/s: the fit of Hui
/// & Gnedin 1997 (MNRAS 292, 27, Appendix A) to the case-B rates of Ferland et al. 1992, for
/// 1 K to 1e9 K. At 1e4 K it gives 2.59e-13, the value RT06 uses.
pub fn case_b_recombination(kelvin: f64) -> f64 {
    let lambda = 2.0 * 157_807.0 / kelvin;
    2.753e-14 * lambda.powf(1.5) / (1.0 + (lambda / 2.74).powf(0.407)).powf(2.242)
}

/// Strömgren radius in cm of a star emitting `photons` ionizing photons per second into
/// hydrogen of number density `density` (cm⁻³) at `kelvin`: R_S = (3 Q / (4π n² α_B))^(1/3).
pub fn stromgren_radius(photons: f64, density: f64, kelvin: f64) -> f64 {
    (3.0 * photons / (4.0 * std::f64::consts::PI * density * density * case_b_recombination(kelvin))).cbrt()
}

/// Recombination time in seconds, 1/(n α_B), of hydrogen of density `density` at `kelvin`.
pub fn recombination_time(density: f64, kelvin: f64) -> f64 {
    1.0 / (density * case_b_recombination(kelvin))
}

/// The I-front of a star turned on in uniform neutral gas, `seconds` later, in cm:
/// r_I(t) = R_S (1 - e^(-t/t_rec))^(1/3) (Spitzer 1978; RT06 eq. 3).
pub fn front_radius(photons: f64, density: f64, kelvin: f64, seconds: f64) -> f64 {
    let t = seconds / recombination_time(density, kelvin);
    stromgren_radius(photons, density, kelvin) * (-(-t).exp_m1()).cbrt()
}

/// Which model turns the density into light.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize), serde(rename_all = "lowercase"))]
pub enum Model {
    /// The thesis's bands of optical depth toward the stars.
    #[default]
    Thesis,
    /// Photoionization: the stars' ionizing photons through the gas, the ionized fraction from
    /// the balance of ionization and recombination, the lines from the ionization state
    /// (`bake::photoionization`).
    Physical,
}

impl Model {
    /// Every model, in the order the help lists them.
    pub const ALL: [Model; 2] = [Model::Thesis, Model::Physical];

    /// Whether it is the thesis's (the default, which files leave out).
    pub fn is_thesis(&self) -> bool {
        *self == Model::Thesis
    }

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Model::Thesis => "thesis",
            Model::Physical => "physical",
        }
    }
}

/// The physical model's inputs. The default is an O7 V star in 100 cm⁻³ gas, a 16 pc cube.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default, deny_unknown_fields)
)]
pub struct PhysicalParams {
    /// The cube's side, in parsecs. Default 16.
    pub cube_size_pc: f64,
    /// Hydrogen number density in cm⁻³ where the hydrogen channel is 1: n_H = N0 ρ_H. Default 100.
    pub hydrogen_density: f64,
    /// Ionizing photons per second: one value for every star, or one per star. Default
    /// 10^48.75, an O7 V star ([`O7V_PHOTONS`]).
    pub ionizing_photons: Vec<f64>,
    /// Gas temperature in kelvin, which sets the recombination coefficient. Default 1e4.
    pub temperature: f64,
    /// Megayears since the stars turned on in neutral gas; none for the equilibrium.
    #[cfg_attr(feature = "serde", serde(skip_serializing_if = "Option::is_none"))]
    pub age: Option<f64>,
}

impl Default for PhysicalParams {
    fn default() -> Self {
        PhysicalParams {
            cube_size_pc: 16.0,
            hydrogen_density: 100.0,
            ionizing_photons: vec![O7V_PHOTONS],
            temperature: 1e4,
            age: None,
        }
    }
}

/// Ionizing photons per second of an O7 V star: 10^48.75 (Martins, Schaerer & Hillier 2005, A&A
/// 436, 1049, Table 1, the observational effective-temperature scale: T_eff = 35 500 K).
pub const O7V_PHOTONS: f64 = 5.623_413_251_903_491e48;

impl PhysicalParams {
    /// The longest age accepted, in recombination times of density N0: 200 time steps of a tenth.
    /// Past a few the gas is at its equilibrium (within e^-20 at 20), which leaving `--age` out
    /// gives at once.
    pub const MAX_AGE_RECOMBINATIONS: f64 = 20.0;

    /// The longest age accepted at this density, in megayears.
    pub fn max_age(&self) -> f64 {
        Self::MAX_AGE_RECOMBINATIONS * self.recombination_time() / MEGAYEAR_S
    }

    /// Whether every field has its default (files then leave the table out).
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Star `k`'s photon rate.
    pub fn photons(&self, k: usize) -> f64 {
        if self.ionizing_photons.len() == 1 { self.ionizing_photons[0] } else { self.ionizing_photons[k] }
    }

    /// Case-B recombination coefficient at the temperature, in cm³/s.
    pub fn recombination(&self) -> f64 {
        case_b_recombination(self.temperature)
    }

    /// Recombination time of density N0, in seconds.
    pub fn recombination_time(&self) -> f64 {
        recombination_time(self.hydrogen_density, self.temperature)
    }

    /// Checks every field for `stars` stars; the error names the option at fault.
    pub fn validate(&self, stars: usize) -> Result<()> {
        let positive = |name: &'static str, v: f64, expected: &str| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(Error::invalid(name, expected, v)) }
        };
        positive("cube-size-pc", self.cube_size_pc, "a positive size in parsecs")?;
        positive("hydrogen-density", self.hydrogen_density, "a positive density in cm^-3")?;
        positive("temperature", self.temperature, "a positive temperature in kelvin")?;
        if !(1.0..=1e9).contains(&self.temperature) {
            return Err(Error::invalid("temperature", "a temperature in [1, 1e9] K", self.temperature));
        }
        if self.ionizing_photons.len() != 1 && self.ionizing_photons.len() != stars {
            return Err(Error::invalid(
                "ionizing-photons",
                format!("one rate, or one per star ({stars})"),
                format!("{} rates", self.ionizing_photons.len()),
            ));
        }
        for &q in &self.ionizing_photons {
            positive("ionizing-photons", q, "positive photon rates per second")?;
        }
        if let Some(age) = self.age {
            if !(age.is_finite() && age >= 0.0) {
                return Err(Error::invalid("age", "an age in megayears, 0 or more", age));
            }
            let recombinations = age * MEGAYEAR_S / self.recombination_time();
            if recombinations > Self::MAX_AGE_RECOMBINATIONS {
                return Err(Error::invalid(
                    "age",
                    format!(
                        "at most {} recombination times ({:.4e} Myr at this density; leave --age out for the equilibrium)",
                        Self::MAX_AGE_RECOMBINATIONS,
                        self.max_age()
                    ),
                    age,
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rt06_test_1_has_its_published_scales() {
        // Iliev et al. 2006, §3.1: n = 1e-3, T = 1e4 K, Q = 5e48 /s: t_rec = 122.4 Myr, R_S = 5.4 kpc.
        let t_rec = recombination_time(1e-3, 1e4) / MEGAYEAR_S;
        assert!((t_rec - 122.4).abs() < 0.5, "{t_rec} Myr");
        let r = stromgren_radius(5e48, 1e-3, 1e4) / PARSEC_CM;
        assert!((r - 5400.0).abs() < 30.0, "{r} pc");
        assert!((case_b_recombination(1e4) - 2.59e-13).abs() < 0.01e-13);
        // The front reaches R_S (1 - 1/e)^(1/3) after one recombination time.
        let front = front_radius(5e48, 1e-3, 1e4, t_rec * MEGAYEAR_S) / PARSEC_CM;
        assert!((front / r - (1.0 - (-1.0f64).exp()).cbrt()).abs() < 1e-9);
    }

    #[test]
    fn the_recombination_coefficient_falls_with_temperature() {
        // Osterbrock & Ferland 2006, Table 2.1: alpha_B at 5000, 10 000 and 20 000 K.
        for (kelvin, table) in [(5e3, 4.54e-13), (1e4, 2.59e-13), (2e4, 1.43e-13)] {
            let fit = case_b_recombination(kelvin);
            assert!((fit / table - 1.0).abs() < 0.01, "{kelvin} K: {fit:e} vs {table:e}");
        }
    }

    #[test]
    fn bad_values_name_their_option() {
        let name = |p: PhysicalParams| match p.validate(1) {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("{other:?}"),
        };
        let d = PhysicalParams::default;
        assert_eq!(name(PhysicalParams { cube_size_pc: 0.0, ..d() }), "cube-size-pc");
        assert_eq!(name(PhysicalParams { cube_size_pc: f64::NAN, ..d() }), "cube-size-pc");
        assert_eq!(name(PhysicalParams { hydrogen_density: -1.0, ..d() }), "hydrogen-density");
        assert_eq!(name(PhysicalParams { ionizing_photons: vec![f64::INFINITY], ..d() }), "ionizing-photons");
        assert_eq!(name(PhysicalParams { ionizing_photons: vec![1e48, 2e48], ..d() }), "ionizing-photons");
        assert_eq!(name(PhysicalParams { temperature: 0.0, ..d() }), "temperature");
        assert_eq!(name(PhysicalParams { age: Some(-1.0), ..d() }), "age");
        assert_eq!(name(PhysicalParams { age: Some(1e9), ..d() }), "age");
        d().validate(1).unwrap();
        PhysicalParams { ionizing_photons: vec![1e48, 2e48], ..d() }.validate(2).unwrap();
    }
}
