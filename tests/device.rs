//! Device choice: by platform:device index, by name substring, and a clear error for no match.

use dem::runtime::{DemError, Device, list_devices};

#[test]
fn devices_are_found_by_index_and_by_name() {
    let devices = list_devices().unwrap();
    assert!(!devices.is_empty());
    let (first, _) = &devices[0];
    let by_index = Device::select(Some(&format!(
        "{}:{}",
        first.platform_index, first.device_index
    )))
    .unwrap();
    assert_eq!(by_index.info(), first);
    let needle = first.name.split_whitespace().next().unwrap().to_uppercase();
    let by_name = Device::select(Some(&needle)).unwrap();
    assert!(by_name.info().name.to_uppercase().contains(&needle));
    // The default prefers a GPU, else takes the first device.
    let default = Device::select(None).unwrap();
    match devices.iter().find(|(i, _)| i.is_gpu) {
        Some((gpu, _)) => assert_eq!(default.info(), gpu),
        None => assert_eq!(default.info(), first),
    }
}

#[test]
fn an_unknown_device_is_a_typed_error_listing_the_devices() {
    let err = Device::select(Some("no-such-device-anywhere")).unwrap_err();
    let DemError::NoDevice {
        ref selector,
        ref available,
    } = err
    else {
        panic!("{err:?}");
    };
    assert_eq!(selector, "no-such-device-anywhere");
    assert!(!available.is_empty());
    assert!(err.to_string().contains("no-such-device-anywhere"));
    assert!(Device::select(Some("99:99")).is_err());
}
