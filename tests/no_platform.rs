//! With a loader but no driver (an empty vendor directory), device discovery fails with
//! `CL_PLATFORM_NOT_FOUND_KHR`, reported as a typed error that says what to install.
//! This file is its own test process, so the loader sees the empty directory from its first call.

use dem::runtime::{DemError, Device};

#[test]
fn no_platform_is_a_typed_error_that_says_what_to_install() {
    let empty = std::env::temp_dir().join(format!("dem-no-vendors-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    // SAFETY: the only test of this process, run before any other thread reads the environment.
    unsafe { std::env::set_var("OCL_ICD_VENDORS", &empty) };
    let err = Device::from_env().unwrap_err();
    assert!(matches!(err, DemError::NoPlatform), "{err:?}");
    assert!(err.to_string().contains("pocl-opencl-icd"), "{err}");
    std::fs::remove_dir_all(&empty).unwrap();
}
