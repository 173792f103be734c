//! The macros outside the facade: with `crate = ::dem_dsl`, an annotated function keeps its host
//! twin and gets a descriptor whose calls are checked against their callees.

use dem_dsl::{DslType, HostFn, Kind, Real, Real3};

/// Spreads the low 10 bits of `v` three apart.
#[dem_macros::kernel(crate = ::dem_dsl)]
fn spread(v: u64) -> u64 {
    let mut v = v & 0x3FF;
    v = (v | (v << 16)) & 0x030000FF;
    v = (v | (v << 8)) & 0x0300F00F;
    v = (v | (v << 4)) & 0x030C30C3;
    (v | (v << 2)) & 0x09249249
}

#[dem_macros::hash(crate = ::dem_dsl)]
fn morton10(x: i64, y: i64, z: i64) -> u64 {
    let sx: u64 = spread(x as u64);
    let sy: u64 = spread(y as u64);
    let sz: u64 = spread(z as u64);
    sx | (sy << 1) | (sz << 2)
}

#[dem_macros::body_force(crate = ::dem_dsl)]
fn sink(_x: Real3, v: Real3, m: Real, _r: Real, _t: Real) -> Real3 {
    Real3::new(0.0, 0.0, -9.81 * m) - v
}

#[dem_macros::wall_motion(crate = ::dem_dsl)]
fn still(_body: u32, _time: Real) -> Real3 {
    Real3::ZERO
}

#[test]
fn host_twins_and_descriptors() {
    assert_eq!(morton10(1, 1, 1), 0b111);
    assert_eq!(morton10(3, 0, 0), 0b1001);
    let f = MORTON10_DEVICE;
    assert_eq!(
        (f.name, f.rust_name, f.kind),
        ("dsl_morton10", "morton10", Kind::Hash)
    );
    assert_eq!(f.ret, DslType::U64);
    assert_eq!(f.dependencies, [SPREAD_DEVICE]);
    assert!(matches!(f.host, HostFn::Hash(h) if h(2, 0, 1) == morton10(2, 0, 1)));
    assert_eq!(f.validate_as(Kind::Hash, 0), Ok(()));
    let source = f.render(&[]).unwrap();
    assert!(
        source.find("inline ulong dsl_spread(").unwrap()
            < source.find("inline ulong dsl_morton10(").unwrap(),
        "{source}"
    );
    assert_eq!(SINK_DEVICE.kind, Kind::BodyForce);
    assert!(matches!(SINK_DEVICE.host, HostFn::BodyForce(_)));
    assert!(SINK_DEVICE.validate_as(Kind::WallMotion, 0).is_err());
    assert_eq!(STILL_DEVICE.validate_as(Kind::WallMotion, 0), Ok(()));
    assert_eq!(still(0, 1.0), Real3::ZERO);
}
