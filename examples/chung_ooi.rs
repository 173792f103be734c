//! The Chung & Ooi (2011) benchmark tests against their closed forms.
//!
//! Writes `chung_ooi_test4.csv` (oblique impacts, 5° … 85°: rebound spin and tangential
//! restitution, simulated and closed form) and `chung_ooi_errors.csv` (tests 1–3: relative error
//! of δ_max, F_max, t_c and e for several time steps and both precisions) to `--out`, and prints
//! the error table as Markdown.
//!
//! ```text
//! cargo run --release --example chung_ooi -- --out out
//! ```

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Result;
use clap::Parser;
use dem::runtime::probe::record_impact;
use dem::runtime::{
    Device, HashFunction, HertzImpact, Material, PairConstants, Particle, Precision, Scene,
    SearchOptions, Simulation, SimulationOptions, TableSize, Wall, write_atomically,
};

/// Chung & Ooi tests 1–4 against their closed forms.
#[derive(Debug, Parser)]
#[command(version)]
struct Args {
    /// Folder for the CSV files.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// Device: `P:D` or a name substring (default: DEM_DEVICE, else the first GPU, else the CPU).
    #[arg(long)]
    device: Option<String>,
}

const PI: f64 = std::f64::consts::PI;

fn mass(m: &Material, r: f64) -> f64 {
    m.density * 4.0 / 3.0 * PI * r.powi(3)
}

fn options(dt: f64, precision: Precision) -> SimulationOptions {
    let mut o = SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2).with_precision(precision),
        dt,
    );
    // The sweep goes to coarse steps on purpose.
    o.time_step_policy = dem::runtime::TimeStepPolicy::Warn;
    o.min_steps_per_contact = 1.0;
    o
}

/// A sphere of radius `r` just above a rigid plane z = 0 (wall material `wall`), moving at `v`.
fn on_wall(sphere: Material, wall: Material, r: f64, v: [f64; 3]) -> Scene {
    Scene {
        materials: vec![sphere],
        wall_materials: vec![wall],
        particles: vec![Particle::at([0.0, 0.0, r * 1.001], r, 0).with_velocity(v)],
        walls: vec![Wall::plane([0.0; 3], [0.0, 0.0, 1.0], 0)],
        ..Scene::default()
    }
}

/// Two spheres of radius `r` approaching head-on, each at `speed`.
fn head_on(material: Material, r: f64, speed: f64) -> Scene {
    Scene {
        materials: vec![material],
        particles: vec![
            Particle::at([-r * 1.001, 0.0, 0.0], r, 0).with_velocity([speed, 0.0, 0.0]),
            Particle::at([r * 1.001, 0.0, 0.0], r, 0).with_velocity([-speed, 0.0, 0.0]),
        ],
        ..Scene::default()
    }
}

fn wall_overlap(s: &dem::runtime::ParticleStates) -> f64 {
    s.radii[0] - s.positions[0][2]
}

fn pair_overlap(s: &dem::runtime::ParticleStates) -> f64 {
    let p = &s.positions;
    let d: f64 = (0..3)
        .map(|a| (p[1][a] - p[0][a]).powi(2))
        .sum::<f64>()
        .sqrt();
    s.radii[0] + s.radii[1] - d
}

/// Errors are reported as their message and causes, without a backtrace even with
/// `RUST_BACKTRACE` set (`dem::cli`); panics, which are bugs, keep theirs.
fn main() -> std::process::ExitCode {
    dem::cli::exit_code(program())
}

fn program() -> Result<()> {
    let args = Args::parse();
    let device = match &args.device {
        Some(sel) => Device::select(Some(sel)),
        None => Device::from_env(),
    }?;
    println!("device: {}", device.info());
    std::fs::create_dir_all(&args.out)?;

    // Test 4: oblique impacts on an aluminium-alloy wall.
    let (mu, e, r, speed) = (0.092, 0.98, 2.5e-3, 3.9);
    let alumina = Material {
        friction: mu,
        restitution: e,
        ..Material::elastic(380e9, 0.23, 4000.0)
    };
    let alloy = Material {
        friction: mu,
        restitution: e,
        ..Material::elastic(70e9, 0.33, 2700.0)
    };
    let mut csv = String::from(
        "angle_deg,tan_theta,gross_sliding,spin_rad_s,spin_closed_rad_s,e_t,e_t_closed\n",
    );
    for angle in (5..=85).step_by(5) {
        let theta = f64::from(angle).to_radians();
        let (vt, vn) = (speed * theta.sin(), speed * theta.cos());
        let closed = HertzImpact::new(
            PairConstants::new(&alumina, &alloy).e_star,
            r,
            mass(&alumina, r),
            vn,
        );
        let mut sim = Simulation::new(
            &device,
            &on_wall(alumina, alloy, r, [vt, 0.0, -vn]),
            &options(closed.duration / 500.0, Precision::F64),
        )?;
        let got = record_impact(&mut sim, wall_overlap, 1_000_000)?;
        let sliding = theta.tan() >= 3.5 * mu * (1.0 + e);
        let (spin, et) = if sliding {
            (
                2.5 * mu * (1.0 + e) * vn / r,
                1.0 - mu * (1.0 + e) / theta.tan(),
            )
        } else {
            (f64::NAN, f64::NAN)
        };
        writeln!(
            csv,
            "{angle},{:.6},{sliding},{:.4},{spin:.4},{:.6},{et:.6}",
            theta.tan(),
            got.angular_velocity[1],
            got.velocity[0] / vt
        )?;
    }
    let test4 = args.out.join("chung_ooi_test4.csv");
    write_atomically(&test4, csv.as_bytes())?;
    println!("wrote {}", test4.display());

    // Tests 1–3: errors against the closed forms for several time steps.
    let glass = Material::elastic(48e9, 0.20, 2800.0);
    let rigid = Material::elastic(f64::INFINITY, 0.3, 1.0);
    let aluminium = Material::elastic(70e9, 0.30, 2699.0);
    let cast_iron = Material {
        restitution: 0.5,
        ..Material::elastic(100e9, 0.25, 7000.0)
    };
    let rigid_half = Material {
        restitution: 0.5,
        ..rigid
    };
    let mut table = String::from(
        "| precision | steps per t_c | test 1 δ_max | test 1 F_max | test 1 t_c | test 2 δ_max | test 2 t_c | test 3 e (0.5) |\n|---|---|---|---|---|---|---|---|\n",
    );
    let mut errors = String::from(
        "precision,steps_per_contact,t1_overlap,t1_force,t1_duration,t2_overlap,t2_duration,t3_restitution\n",
    );
    for precision in [Precision::F64, Precision::F32, Precision::Mixed] {
        for steps in [10.0, 20.0, 50.0, 100.0, 500.0] {
            let rel = |a: f64, b: f64| (a / b - 1.0).abs();
            let c1 = HertzImpact::new(
                PairConstants::new(&glass, &glass).e_star,
                0.005,
                mass(&glass, 0.01) / 2.0,
                20.0,
            );
            let mut sim = Simulation::new(
                &device,
                &head_on(glass, 0.01, 10.0),
                &options(c1.duration / steps, precision),
            )?;
            let g1 = record_impact(&mut sim, pair_overlap, 1_000_000)?;
            let c2 = HertzImpact::new(
                PairConstants::new(&aluminium, &rigid).e_star,
                0.1,
                mass(&aluminium, 0.1),
                0.2,
            );
            let mut sim = Simulation::new(
                &device,
                &on_wall(aluminium, rigid, 0.1, [0.0, 0.0, -0.2]),
                &options(c2.duration / steps, precision),
            )?;
            let g2 = record_impact(&mut sim, wall_overlap, 1_000_000)?;
            let c3 = HertzImpact::new(
                PairConstants::new(&cast_iron, &rigid_half).e_star,
                2.5e-3,
                mass(&cast_iron, 2.5e-3),
                3.9,
            );
            let mut sim = Simulation::new(
                &device,
                &on_wall(cast_iron, rigid_half, 2.5e-3, [0.0, 0.0, -3.9]),
                &options(c3.duration / steps, precision),
            )?;
            let g3 = record_impact(&mut sim, wall_overlap, 1_000_000)?;
            let row = [
                rel(g1.max_overlap, c1.max_overlap),
                rel(g1.max_force, c1.max_force),
                rel(g1.duration, c1.duration),
                rel(g2.max_overlap, c2.max_overlap),
                rel(g2.duration, c2.duration),
                rel(g3.velocity[2] / 3.9, 0.5),
            ];
            writeln!(
                errors,
                "{},{steps},{}",
                precision.name(),
                row.iter()
                    .map(|x| format!("{x:.3e}"))
                    .collect::<Vec<_>>()
                    .join(",")
            )?;
            writeln!(
                table,
                "| {} | {steps} | {} |",
                precision.name(),
                row.iter()
                    .map(|x| format!("{:.2e}", x))
                    .collect::<Vec<_>>()
                    .join(" | ")
            )?;
        }
    }
    let errors_path = args.out.join("chung_ooi_errors.csv");
    write_atomically(&errors_path, errors.as_bytes())?;
    println!("wrote {}\n\n{table}", errors_path.display());
    Ok(())
}
