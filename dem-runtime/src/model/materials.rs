//! Materials, the per-pair contact constants the device reads, and time-step estimates.
//!
//! Pair rules: `E* = [(1−ν₁²)/E₁ + (1−ν₂²)/E₂]⁻¹`, `G* = [(2−ν₁)/G₁ + (2−ν₂)/G₂]⁻¹` with
//! `G = E / (2(1+ν))`; friction, rolling friction and restitution of a pair are the geometric means
//! of the two materials' values (so a frictionless wall gives a frictionless pair). A rigid wall is
//! a material with `youngs_modulus = f64::INFINITY`.

use crate::error::{DemError, Limit, Result};

/// Elastic and contact properties of a particle or wall material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Young's modulus E in Pa (> 0; `f64::INFINITY` for a rigid wall).
    pub youngs_modulus: f64,
    /// Poisson's ratio ν, in (−1, 0.5).
    pub poisson_ratio: f64,
    /// Density in kg/m³ (> 0; not used for walls).
    pub density: f64,
    /// Coulomb friction coefficient μ (≥ 0).
    pub friction: f64,
    /// Coefficient of restitution e, in (0, 1].
    pub restitution: f64,
    /// Rolling friction coefficient μ_r (≥ 0; 0 = none).
    pub rolling_friction: f64,
}

impl Material {
    /// A material with the given elastic constants and density, frictionless, e = 1.
    pub fn elastic(youngs_modulus: f64, poisson_ratio: f64, density: f64) -> Material {
        Material {
            youngs_modulus,
            poisson_ratio,
            density,
            friction: 0.0,
            restitution: 1.0,
            rolling_friction: 0.0,
        }
    }

    /// Shear modulus `E / (2(1+ν))`.
    pub fn shear_modulus(&self) -> f64 {
        self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Checks every field against its limits; `what` names the material in the error
    /// (e.g. `materials[2]`).
    ///
    /// # Errors
    /// [`DemError::InvalidInput`] naming the field and the limit.
    pub fn validate(&self, what: &str) -> Result<()> {
        let bad = |field: &str, value: f64, limit: Limit| {
            Err(DemError::InvalidInput {
                field: format!("{what}.{field}"),
                value: value.to_string(),
                limit,
            })
        };
        if self.youngs_modulus.is_nan() || self.youngs_modulus <= 0.0 {
            return bad(
                "youngs_modulus",
                self.youngs_modulus,
                Limit::Rule("must be > 0 (infinite = rigid)".into()),
            );
        }
        if !(self.poisson_ratio > -1.0 && self.poisson_ratio < 0.5) {
            return bad(
                "poisson_ratio",
                self.poisson_ratio,
                Limit::Interval {
                    min: -1.0,
                    min_open: true,
                    max: 0.5,
                    max_open: true,
                },
            );
        }
        if !(self.density > 0.0 && self.density.is_finite()) {
            return bad("density", self.density, Limit::Positive);
        }
        if !(self.friction >= 0.0 && self.friction.is_finite()) {
            return bad("friction", self.friction, Limit::NonNegative);
        }
        if !(self.restitution > 0.0 && self.restitution <= 1.0) {
            return bad(
                "restitution",
                self.restitution,
                Limit::Interval {
                    min: 0.0,
                    min_open: true,
                    max: 1.0,
                    max_open: false,
                },
            );
        }
        if !(self.rolling_friction >= 0.0 && self.rolling_friction.is_finite()) {
            return bad(
                "rolling_friction",
                self.rolling_friction,
                Limit::NonNegative,
            );
        }
        Ok(())
    }
}

/// Contact constants of a pair of materials.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairConstants {
    /// Effective Young's modulus E*.
    pub e_star: f64,
    /// Effective shear modulus G*.
    pub g_star: f64,
    /// Normal damping factor α: damping force α √(m* k) δ^¼ δ̇ with k = 4/3 E* √R*.
    pub alpha_n: f64,
    /// Tangential damping factor: damping γ_t √(k_t m*) with k_t = 8 G* √(R* δ).
    pub gamma_t: f64,
    /// Friction coefficient.
    pub friction: f64,
    /// Rolling friction coefficient.
    pub rolling_friction: f64,
    /// Restitution coefficient the damping reproduces.
    pub restitution: f64,
}

/// Reals per pair in the device table (see `templates/solver.cl`).
pub(crate) const PAIR_STRIDE: usize = 8;

/// Normal damping factor that makes a Hertz contact with damping `α √(m* k) δ^¼ δ̇` rebound with
/// restitution `e` exactly, provided the contact lasts until the overlap returns to zero:
/// `α = √5 (−ln e) / √(π² + ln² e)` (verified against a fine ODE integration in the tests).
pub fn damping_for_restitution(e: f64) -> f64 {
    let l = e.ln();
    5f64.sqrt() * (-l) / (std::f64::consts::PI.powi(2) + l * l).sqrt()
}

impl PairConstants {
    /// Constants of the pair `a`–`b`.
    pub fn new(a: &Material, b: &Material) -> PairConstants {
        let compliance = |m: &Material| (1.0 - m.poisson_ratio.powi(2)) / m.youngs_modulus;
        let shear_compliance = |m: &Material| (2.0 - m.poisson_ratio) / m.shear_modulus();
        let restitution = (a.restitution * b.restitution).sqrt();
        let alpha_n = damping_for_restitution(restitution);
        PairConstants {
            e_star: 1.0 / (compliance(a) + compliance(b)),
            g_star: 1.0 / (shear_compliance(a) + shear_compliance(b)),
            alpha_n,
            // LIGGGHTS: γ_t = −2 √(5/6) β √(S_t m*), β = ln e / √(ln² e + π²) = −α / √5.
            gamma_t: 2.0 * (5.0f64 / 6.0).sqrt() * alpha_n / 5f64.sqrt(),
            friction: (a.friction * b.friction).sqrt(),
            rolling_friction: (a.rolling_friction * b.rolling_friction).sqrt(),
            restitution,
        }
    }

    pub(crate) fn to_row(self) -> [f64; PAIR_STRIDE] {
        [
            self.e_star,
            self.g_star,
            self.alpha_n,
            self.gamma_t,
            self.friction,
            self.rolling_friction,
            0.0,
            0.0,
        ]
    }
}

/// The device table of `rows × cols` pairs, row-major.
pub(crate) fn pair_table(rows: &[Material], cols: &[Material]) -> Vec<f64> {
    rows.iter()
        .flat_map(|a| {
            cols.iter()
                .flat_map(move |b| PairConstants::new(a, b).to_row())
        })
        .collect()
}

/// Rayleigh time `π R √(ρ/G) / (0.1631 ν + 0.8766)` of a sphere of radius `radius`.
pub fn rayleigh_time(material: &Material, radius: f64) -> f64 {
    std::f64::consts::PI * radius * (material.density / material.shear_modulus()).sqrt()
        / (0.1631 * material.poisson_ratio + 0.8766)
}

/// Hertz contact duration `2.8683 (m*² / (R* E*² v))^⅕` of an elastic impact at speed `speed`.
pub fn hertz_contact_time(e_star: f64, r_star: f64, m_star: f64, speed: f64) -> f64 {
    2.8683 * (m_star * m_star / (r_star * e_star * e_star * speed)).powf(0.2)
}

/// Closed-form elastic Hertz impact: maximum overlap, maximum force and contact duration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzImpact {
    /// δ_max = (15 m* v² / (16 E* √R*))^⅖.
    pub max_overlap: f64,
    /// F_max = 4/3 E* √R* δ_max^{3/2}.
    pub max_force: f64,
    /// t_c = 2.9433 δ_max / v.
    pub duration: f64,
}

impl HertzImpact {
    /// The closed form for effective modulus, radius and mass and impact speed `speed`.
    pub fn new(e_star: f64, r_star: f64, m_star: f64, speed: f64) -> HertzImpact {
        let max_overlap =
            (15.0 * m_star * speed * speed / (16.0 * e_star * r_star.sqrt())).powf(0.4);
        HertzImpact {
            max_overlap,
            max_force: 4.0 / 3.0 * e_star * r_star.sqrt() * max_overlap.powf(1.5),
            duration: 2.9433 * max_overlap / speed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The dimensionless Hertz–damper ODE x'' + α x^¼ x' + x^{3/2} = 0, x(0) = 0, x'(0) = 1,
    /// integrated with RK4 until x returns to 0: the rebound speed is the restitution.
    fn realised_restitution(alpha: f64) -> f64 {
        let acc = |x: f64, v: f64| {
            let xp = x.max(0.0);
            -alpha * xp.powf(0.25) * v - xp.powf(1.5)
        };
        let (mut x, mut v, mut t, h) = (0.0f64, 1.0f64, 0.0, 1e-5);
        loop {
            let (k1x, k1v) = (v, acc(x, v));
            let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
            let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
            let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
            let xn = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            let vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            t += h;
            if xn <= 0.0 && t > 0.01 {
                return -(v + (vn - v) * x / (x - xn));
            }
            (x, v) = (xn, vn);
        }
    }

    #[test]
    fn damping_reproduces_restitution_exactly() {
        for e in [0.2, 0.35, 0.5, 0.7, 0.9, 0.98] {
            let got = realised_restitution(damping_for_restitution(e));
            assert!((got - e).abs() < 1e-6, "e = {e}: realised {got}");
        }
        assert_eq!(damping_for_restitution(1.0), 0.0);
    }

    #[test]
    fn closed_forms_match_chung_ooi_test_1_glass() {
        // Two glass spheres R = 0.01 m at 10 m/s each: relative speed 20 m/s.
        let glass = Material::elastic(48e9, 0.2, 2800.0);
        let pair = PairConstants::new(&glass, &glass);
        let m = 2800.0 * 4.0 / 3.0 * std::f64::consts::PI * 1e-6;
        let impact = HertzImpact::new(pair.e_star, 0.005, m / 2.0, 20.0);
        assert!(
            (impact.max_overlap / 274.1e-6 - 1.0).abs() < 2e-3,
            "{impact:?}"
        );
        assert!(
            (impact.max_force / 10.697e3 - 1.0).abs() < 2e-3,
            "{impact:?}"
        );
        assert!(
            (impact.duration / 40.34e-6 - 1.0).abs() < 2e-3,
            "{impact:?}"
        );
        let tc = hertz_contact_time(pair.e_star, 0.005, m / 2.0, 20.0);
        assert!((tc / impact.duration - 1.0).abs() < 1e-3);
    }

    #[test]
    fn rigid_walls_and_bad_values() {
        let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
        let al = Material::elastic(70e9, 0.3, 2699.0);
        let pair = PairConstants::new(&al, &rigid);
        assert!((pair.e_star - 70e9 / (1.0 - 0.09)).abs() < 1.0);
        assert!(rigid.validate("wall").is_ok());
        let mut bad = al;
        bad.poisson_ratio = 0.5;
        let err = bad.validate("materials[0]").unwrap_err().to_string();
        assert!(
            err.contains("materials[0].poisson_ratio") && err.contains("(-1, 0.5)"),
            "{err}"
        );
        bad = al;
        bad.restitution = 0.0;
        assert!(bad.validate("m").is_err());
        bad = al;
        bad.youngs_modulus = -1.0;
        assert!(bad.validate("m").is_err());
        bad = al;
        bad.friction = -0.1;
        assert!(bad.validate("m").is_err());
    }

    #[test]
    fn rayleigh_time_of_the_hopper_particles() {
        let m = Material::elastic(2.36e8, 0.2, 1290.0);
        let t = rayleigh_time(&m, 0.01);
        // π · 0.01 · √(1290 / 9.833e7) / (0.1631 · 0.2 + 0.8766)
        let expected = std::f64::consts::PI * 0.01 * (1290.0f64 / (2.36e8 / 2.4)).sqrt() / 0.90922;
        assert!((t / expected - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_refused_material_names_its_limit_as_data() {
        let mut m = Material::elastic(1e7, 0.3, 2000.0);
        m.poisson_ratio = 0.5;
        let Err(DemError::InvalidInput { field, limit, .. }) = m.validate("materials[0]") else {
            panic!("a Poisson ratio of 0.5 is refused");
        };
        assert_eq!(field, "materials[0].poisson_ratio");
        assert_eq!(
            limit,
            Limit::Interval {
                min: -1.0,
                min_open: true,
                max: 0.5,
                max_open: true
            }
        );
    }
}
