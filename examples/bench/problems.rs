//! The paper's three problems at its sizes (or small ones), and the contact-search variants.

use anyhow::{Result, bail};
use clap::ValueEnum;
use dem::runtime::{
    HashFunction, Material, Precision, Scene, SearchOptions, SimulationOptions, TableSize,
    TimeStepPolicy, rayleigh_time, uniform_wrap_for_box,
};
use dem::scenarios::{avalanche, hopper};

use crate::Scale;

/// One of the paper's benchmark problems.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Problem {
    /// Hopper fill (FIL).
    Fill,
    /// Hopper discharge (DIS): the fill's lattice in the discharge geometry, gate open.
    Discharge,
    /// Artificial avalanche (AVA).
    Avalanche,
}

impl Problem {
    /// All three.
    pub const ALL: [Problem; 3] = [Problem::Fill, Problem::Discharge, Problem::Avalanche];

    /// The paper's abbreviation.
    pub fn label(self) -> &'static str {
        match self {
            Problem::Fill => "FIL",
            Problem::Discharge => "DIS",
            Problem::Avalanche => "AVA",
        }
    }

    /// (particles, radius) of each size.
    pub fn sizes(self, scale: Scale) -> Vec<(usize, f64)> {
        match (self, scale) {
            (Problem::Fill | Problem::Discharge, Scale::Paper) => hopper::PAPER_SIZES.to_vec(),
            (Problem::Avalanche, Scale::Paper) => avalanche::PAPER_SIZES.to_vec(),
            (Problem::Fill | Problem::Discharge, Scale::Small) => [0.06, 0.04]
                .map(|r| (hopper::lattice_side(r).pow(3), r))
                .to_vec(),
            (Problem::Avalanche, Scale::Small) => vec![(1000, 0.2), (3000, 0.15)],
        }
    }

    /// The scene of `count` particles of `radius`.
    pub fn scene(self, count: usize, radius: f64) -> Result<Scene> {
        match self {
            Problem::Fill | Problem::Discharge => {
                let side = (count as f64).cbrt().round() as usize;
                if side.pow(3) != count {
                    bail!("{}: {count} is not a cubic lattice", self.label());
                }
                let mut scene = hopper::fill_scene(radius, side)?;
                if self == Problem::Discharge {
                    scene.walls = hopper::discharge_walls();
                }
                Ok(scene)
            }
            Problem::Avalanche => {
                if !avalanche::block_fits(count, radius) {
                    bail!("AVA: {count} particles of radius {radius} do not fit the chute");
                }
                Ok(avalanche::scene(count, radius)?)
            }
        }
    }

    /// The domain a uniform grid covers.
    pub fn domain(self) -> ([f64; 3], [f64; 3]) {
        match self {
            Problem::Fill => hopper::domain(false),
            Problem::Discharge => hopper::domain(true),
            Problem::Avalanche => avalanche::domain(),
        }
    }

    fn material(self) -> Material {
        match self {
            Problem::Avalanche => avalanche::particle_material(),
            _ => hopper::particle_material(),
        }
    }

    /// The scenario's time step as a fraction of the Rayleigh time (as its example uses).
    pub fn rayleigh_fraction(self) -> f64 {
        match self {
            Problem::Avalanche => 0.1,
            _ => 0.2,
        }
    }

    /// Time step for particles of `radius` at `fraction` of the Rayleigh time.
    pub fn dt(self, radius: f64, fraction: f64) -> f64 {
        fraction * rayleigh_time(&self.material(), radius)
    }
}

/// A contact-search variant: UGM or IGM with a hash function and a table size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// Dense uniform grid.
    Ugm,
    /// Hash table of `factor` × particles buckets.
    Igm(Hash, u32),
}

/// The hash functions, without the uniform one's wrap (which depends on the domain).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Hash {
    /// Wrapped linear cell index.
    Uniform,
    /// Z-order.
    Morton,
    /// Carter–Wegman universal.
    UniversalCw,
    /// Teschner's XOR of prime multiples.
    UniversalTeschner,
}

impl Hash {
    /// All four.
    pub const ALL: [Hash; 4] = [
        Hash::Uniform,
        Hash::Morton,
        Hash::UniversalCw,
        Hash::UniversalTeschner,
    ];

    fn name(self) -> &'static str {
        match self {
            Hash::Uniform => "uniform",
            Hash::Morton => "morton",
            Hash::UniversalCw => "universal-cw",
            Hash::UniversalTeschner => "universal-teschner",
        }
    }
}

impl Variant {
    /// Every hash function at S1, S2 and S5, then the UGM.
    pub fn all() -> Vec<Variant> {
        let mut v: Vec<Variant> = Hash::ALL
            .iter()
            .flat_map(|&h| [1, 2, 5].map(|f| Variant::Igm(h, f)))
            .collect();
        v.push(Variant::Ugm);
        v
    }

    /// `UGM` or `IGM morton S5`.
    pub fn label(self) -> String {
        match self {
            Variant::Ugm => "UGM".into(),
            Variant::Igm(h, f) => format!("IGM {} S{f}", h.name()),
        }
    }

    /// Search options for particles of `radius` in `domain`.
    pub fn options(
        self,
        precision: Precision,
        domain: ([f64; 3], [f64; 3]),
        radius: f64,
    ) -> SearchOptions {
        let (min, max) = domain;
        let o = match self {
            Variant::Ugm => SearchOptions::ugm(min, max),
            Variant::Igm(h, f) => {
                let hash = match h {
                    Hash::Uniform => HashFunction::Uniform {
                        wrap: uniform_wrap_for_box(min, max, 2.0 * radius),
                    },
                    Hash::Morton => HashFunction::Morton,
                    Hash::UniversalCw => HashFunction::UniversalCarterWegman,
                    Hash::UniversalTeschner => HashFunction::UniversalTeschner,
                };
                SearchOptions::igm(hash, TableSize::PerParticle(f))
            }
        };
        o.with_precision(precision)
    }
}

/// Simulation options of `problem` for particles of `radius` with `variant`, at the time step
/// the scenario's example uses ([`Problem::rayleigh_fraction`]).
pub fn simulation_options(
    problem: Problem,
    variant: Variant,
    precision: Precision,
    radius: f64,
) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        variant.options(precision, problem.domain(), radius),
        problem.dt(radius, problem.rayleigh_fraction()),
    );
    // Warn, never refuse: the time step is the examples' own, and a benchmark should not stop on
    // the check's estimate of the impact speed.
    o.time_step_policy = TimeStepPolicy::Warn;
    o.min_steps_per_contact = 1.0;
    o.max_rayleigh_fraction = 1.0;
    o
}
