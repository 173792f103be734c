//! Custom device code written in Rust with the kernel DSL: grains settle in a liquid on a floor
//! whose right half is a gate; the gate slides open and the grains fall into the bin below.
//!
//! * `#[dem::body_force]` `drag_and_buoyancy`: Stokes drag and buoyancy of the liquid;
//! * `#[dem::wall_motion]` `gate`: wall [`GATE`] slides +x at [`GATE_SPEED`] between
//!   [`GATE_OPENS`] and [`GATE_OPENS`] + [`GATE_TRAVEL`] / [`GATE_SPEED`];
//! * `#[dem::hash]` `mixed_cell_hash` (with the `#[dem::kernel]` helper `fmix64`): the contact
//!   search's cell hash.
//!
//! Each function is also an ordinary Rust function: `tests/custom_kernels.rs` compares them with
//! the device and checks the terminal velocity and the gate's travel.
//!
//! ```text
//! cargo run --release --example custom_kernels -- --time 0.6
//! ```

use anyhow::Result;
use clap::Parser;
use dem::codegen::dsl::{Real, Real3};
use dem::runtime::prelude::*;

/// Viscosity of the liquid in Pa·s.
pub const VISCOSITY: f64 = 0.2;
/// Density of the liquid in kg/m³.
pub const LIQUID_DENSITY: f64 = 1000.0;
/// The wall that is the gate (its index in the scene).
pub const GATE: u32 = 5;
/// Time the gate starts to open, s.
pub const GATE_OPENS: f64 = 0.15;
/// Gate speed while it opens, m/s.
pub const GATE_SPEED: f64 = 0.25;
/// How far the gate slides, m.
pub const GATE_TRAVEL: f64 = 0.05;
/// Particle radius, m.
pub const RADIUS: f64 = 0.004;
/// Half the box width (the gate covers x in `[HALF, 2 HALF]` at first), m.
pub const HALF: f64 = 0.05;

/// Stokes drag `-6πμ r v` and the buoyancy of the displaced liquid, `ρ_f V g` upwards.
#[dem::body_force]
pub fn drag_and_buoyancy(
    _position: Real3,
    velocity: Real3,
    _mass: Real,
    radius: Real,
    _time: Real,
) -> Real3 {
    let pi = std::f64::consts::PI as Real;
    let volume = 4.0 / 3.0 * pi * radius * radius * radius;
    let buoyancy = Real3::new(0.0, 0.0, 1000.0 * volume * 9.81);
    let viscosity: Real = 0.2;
    let drag: Real = stokes_coefficient(viscosity, radius);
    buoyancy - velocity * drag
}

/// `6πμr`: the Stokes drag per unit speed of a sphere of radius `radius`.
#[dem::kernel]
pub fn stokes_coefficient(viscosity: Real, radius: Real) -> Real {
    6.0 * (std::f64::consts::PI as Real) * viscosity * radius
}

/// The gate (wall 5) slides +x at 0.25 m/s from t = 0.15 s for 0.2 s; every other wall rests.
#[dem::wall_motion]
pub fn gate(body: u32, time: Real) -> Real3 {
    if body == 5 && time >= 0.15 && time < 0.15 + 0.05 / 0.25 {
        Real3::new(0.25, 0.0, 0.0)
    } else {
        Real3::ZERO
    }
}

/// MurmurHash3's 64-bit finaliser: every input bit reaches every output bit.
#[dem::kernel]
pub fn fmix64(h: u64) -> u64 {
    let mut h = h ^ (h >> 33);
    h = h.wrapping_mul(0xFF51_AFD7_ED55_8CCD);
    h ^= h >> 33;
    h = h.wrapping_mul(0xC4CE_B9FE_1A85_EC53);
    h ^ (h >> 33)
}

/// A cell hash: the coordinates times three odd constants, combined and finalised.
#[dem::hash]
pub fn mixed_cell_hash(x: i64, y: i64, z: i64) -> u64 {
    let k = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ (z as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    fmix64(k)
}

/// The run's command line.
#[derive(Debug, Parser)]
#[command(
    version,
    about = "Grains in a liquid fall through a sliding gate: custom kernels in Rust"
)]
struct Args {
    /// Simulated time, s.
    #[arg(long, default_value_t = 0.6)]
    time: f64,
    /// Device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long)]
    device: Option<String>,
}

/// The grains (`side`³ on a jittered lattice above the gate), the box, the fixed left half of
/// the floor, the gate (right half), and the bin's floor 0.15 m below.
pub fn scene(side: usize) -> Scene {
    let grain = Material {
        friction: 0.3,
        restitution: 0.3,
        ..Material::elastic(5e6, 0.3, 2500.0)
    };
    let steel = Material {
        friction: 0.3,
        restitution: 0.3,
        ..Material::elastic(2e11, 0.3, 7800.0)
    };
    let spacing = 2.4 * RADIUS;
    // The lattice stands on the gate (right-aligned in the box) as far as it fits.
    let x0 = (2.0 * HALF - side as f64 * spacing).max(0.0);
    let mut particles = Vec::new();
    for i in 0..side {
        for j in 0..side {
            for k in 0..side {
                // A small deterministic jitter so that the columns do not stand exactly stacked.
                let jitter = ((i * 7 + j * 13 + k * 29) % 11) as f64 / 11.0 - 0.5;
                particles.push(Particle::at(
                    [
                        x0 + 0.5 * spacing + i as f64 * spacing + 0.1 * RADIUS * jitter,
                        0.5 * spacing + RADIUS + j as f64 * spacing - 0.1 * RADIUS * jitter,
                        2.0 * RADIUS + k as f64 * spacing,
                    ],
                    RADIUS,
                    0,
                ));
            }
        }
    }
    let w = 2.0 * HALF;
    let floor = |x0: f64, x1: f64| {
        Wall::polygon(
            vec![[x0, 0.0, 0.0], [x1, 0.0, 0.0], [x1, w, 0.0], [x0, w, 0.0]],
            0,
        )
    };
    Scene {
        materials: vec![grain],
        wall_materials: vec![steel],
        particles,
        walls: vec![
            Wall::plane([0.0; 3], [1.0, 0.0, 0.0], 0),
            Wall::plane([w, 0.0, 0.0], [-1.0, 0.0, 0.0], 0),
            Wall::plane([0.0; 3], [0.0, 1.0, 0.0], 0),
            Wall::plane([0.0, w, 0.0], [0.0, -1.0, 0.0], 0),
            floor(0.0, HALF),
            floor(HALF, w),
            Wall::plane([0.0, 0.0, -0.15], [0.0, 0.0, 1.0], 0),
        ],
        gravity: [0.0, 0.0, -9.81],
    }
}

/// The options: the custom hash with a table of twice the particles, the drag and the gate.
pub fn options(dt: f64) -> SimulationOptions {
    SimulationOptions {
        body_force: Some(DRAG_AND_BUOYANCY_DEVICE),
        wall_motion: Some(GATE_DEVICE),
        ..SimulationOptions::new(
            SearchOptions::igm(HashFunction::Custom(MIXED_CELL_HASH_DEVICE), TableSize::S2),
            dt,
        )
    }
}

/// Time step, s (a sixth of the grains' Rayleigh time, 11 steps per wall contact at 1 m/s).
pub const DT: f64 = 8e-5;

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    let args = Args::parse();
    let device = Device::select(args.device.as_deref())?;
    println!("device: {}", device.info());
    let scene = scene(7);
    let mut sim = Simulation::new(&device, &scene, &options(DT))?;
    let below = |sim: &Simulation| -> Result<usize> {
        let s = sim.state()?;
        Ok(s.positions.iter().filter(|p| p[2] < 0.0).count())
    };
    let report_every = (0.05 / DT).round() as u64;
    let steps = (args.time / DT).round() as u64;
    println!(
        "  time s   gate x m   grains below the floor (of {})",
        scene.particles.len()
    );
    for _ in 0..steps / report_every {
        sim.run(report_every)?;
        let gate = sim.wall_offsets()?[GATE as usize][0];
        println!("{:8.3} {:10.4} {:8}", sim.time(), gate, below(&sim)?);
    }
    Ok(())
}
