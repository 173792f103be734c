//! Regressions found in review of the kernel DSL: the program cache tells apart functions that
//! call different helpers of the same name; the speed guard does not stop the motion a body force
//! prescribes; loops evaluate their end once and inclusive ranges end at the type's maximum,
//! on the device as on the host.

use dem::codegen::dsl::{Real, Real3};
use dem::runtime::probe::{DslColumn, evaluate_dsl};
use dem::runtime::{
    Device, HashFunction, Material, Particle, Precision, Scene, SearchOptions, Simulation,
    SimulationOptions, TableSize,
};

mod a {
    use dem::codegen::dsl::{Real, Real3};
    #[dem::kernel]
    pub fn k() -> Real {
        1.0
    }
    #[dem::body_force]
    pub fn f(_x: Real3, _v: Real3, m: Real, _r: Real, _t: Real) -> Real3 {
        let s: Real = k();
        Real3::new(s * m, 0.0, 0.0)
    }
}

mod b {
    use dem::codegen::dsl::{Real, Real3};
    #[dem::kernel]
    pub fn k() -> Real {
        2.0
    }
    #[dem::body_force]
    pub fn f(_x: Real3, _v: Real3, m: Real, _r: Real, _t: Real) -> Real3 {
        let s: Real = k();
        Real3::new(s * m, 0.0, 0.0)
    }
}

fn one_particle() -> Scene {
    Scene {
        materials: vec![Material::elastic(1e5, 0.3, 2500.0)],
        particles: vec![Particle::at([0.0; 3], 0.004, 0)],
        gravity: [0.0; 3],
        ..Scene::default()
    }
}

fn options() -> SimulationOptions {
    SimulationOptions::new(
        SearchOptions::igm(HashFunction::Morton, TableSize::S2),
        5e-4,
    )
}

#[test]
fn functions_calling_different_helpers_of_one_name_get_their_own_programs() {
    assert_ne!(a::F_DEVICE, b::F_DEVICE);
    let device = Device::from_env().unwrap();
    let mut vx = Vec::new();
    for f in [a::F_DEVICE, b::F_DEVICE] {
        let options = SimulationOptions {
            body_force: Some(f),
            ..options()
        };
        let mut sim = Simulation::new(&device, &one_particle(), &options).unwrap();
        sim.run(10).unwrap();
        vx.push(sim.state().unwrap().velocities[0][0]);
    }
    // 10 steps of dt at 1 and 2 m/s².
    assert!((vx[0] - 10.0 * 5e-4).abs() < 1e-12, "{vx:?}");
    assert!((vx[1] - 2.0 * vx[0]).abs() < 1e-12, "{vx:?}");
}

#[dem::body_force]
fn thrust(_x: Real3, _v: Real3, m: Real, _r: Real, _t: Real) -> Real3 {
    Real3::new(20.0 * m, 0.0, 0.0)
}

#[test]
fn a_body_force_is_not_taken_for_an_instability() {
    let device = Device::from_env().unwrap();
    let options = SimulationOptions {
        body_force: Some(THRUST_DEVICE),
        ..options()
    };
    let mut sim = Simulation::new(&device, &one_particle(), &options).unwrap();
    // 0.2 s at 20 m/s²: 4 m/s, beyond what the scene's energy allows (1 m/s).
    sim.run(400).unwrap();
    let v = sim.state().unwrap().velocities[0][0];
    assert!((v - 4.0).abs() < 1e-9, "{v}");
    // An explicit bound still applies.
    let bounded = SimulationOptions {
        max_speed: Some(1.0),
        ..options
    };
    let mut sim = Simulation::new(&device, &one_particle(), &bounded).unwrap();
    assert!(sim.run(400).is_err());
}

#[dem::kernel]
#[allow(clippy::mut_range_bound)] // on purpose: the loop must not see the new bound
fn loops(x: u32) -> u32 {
    let mut n: u32 = x;
    let mut c: u32 = 0;
    for _i in 0..n {
        n += 1;
        c += 1;
        if c > 100 {
            break;
        }
    }
    c += n - x; // the loop grew `n` by its count
    let top: u32 = 4_294_967_295;
    for j in top - x..=top {
        if j == top - 1 {
            continue;
        }
        c += 1;
    }
    c
}

#[test]
fn loops_evaluate_their_end_once_and_stop_at_the_maximum() {
    let device = Device::from_env().unwrap();
    let inputs: Vec<u32> = vec![0, 1, 3, 7];
    let host: Vec<u32> = inputs.iter().map(|&x| loops(x)).collect();
    assert_eq!(host, [1, 3, 9, 21]);
    for precision in [Precision::F32, Precision::F64] {
        let got = evaluate_dsl(
            &device,
            precision,
            LOOPS_DEVICE,
            &[],
            &[DslColumn::U32(inputs.clone())],
        )
        .unwrap();
        assert_eq!(got, DslColumn::U32(host.clone()), "{precision:?}");
    }
}

#[dem::body_force]
#[allow(clippy::unnecessary_cast)] // Real is f64 on the host; the DSL converts only with `as`
fn push_in_double(_x: Real3, _v: Real3, m: Real, _r: Real, _t: Real) -> Real3 {
    let k: f64 = 3.0;
    Real3::new((m as f64 * k) as Real, 0.0, 0.0)
}

#[test]
fn an_f32_program_with_a_double_dsl_function_enables_fp64_and_runs() {
    let device = Device::from_env().unwrap();
    let options = SimulationOptions {
        body_force: Some(PUSH_IN_DOUBLE_DEVICE),
        search: SearchOptions::igm(HashFunction::Morton, TableSize::S2)
            .with_precision(Precision::F32),
        ..options()
    };
    assert!(
        dem::codegen::render_solver(&{
            let mut spec = *Simulation::new(&device, &one_particle(), &options)
                .unwrap()
                .spec();
            spec.features.body_force = Some(PUSH_IN_DOUBLE_DEVICE);
            spec
        })
        .unwrap()
        .contains("cl_khr_fp64 : enable")
    );
    let mut sim = Simulation::new(&device, &one_particle(), &options).unwrap();
    sim.run(10).unwrap();
    let v = sim.state().unwrap().velocities[0][0];
    assert!((v - 10.0 * 5e-4 * 3.0).abs() < 1e-6, "{v}");
}
