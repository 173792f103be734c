//! `DEM_NO_INSTALL=1` with no OpenCL driver: the task refuses, names the variable, and neither
//! announces nor attempts an install.
//!
//! No driver is simulated on any machine, PoCL installed or not, by pointing the ICD loader's
//! vendor folder (`OCL_ICD_VENDORS`) at an empty folder. `PATH` holds only stand-ins for `apt-get`,
//! `sudo` and `id` that record being called, so even a broken refusal could not install anything.

use std::os::unix::fs::PermissionsExt;
use std::process::Command;

#[test]
fn dem_no_install_refuses_without_claiming_to_install() {
    let dir = std::env::temp_dir().join(format!("xtask-no-install-{}", std::process::id()));
    let bin = dir.join("bin");
    let vendors = dir.join("vendors");
    let called = dir.join("called");
    std::fs::create_dir_all(&bin).unwrap();
    std::fs::create_dir_all(&vendors).unwrap();
    for tool in ["apt-get", "sudo", "id"] {
        let path = bin.join(tool);
        std::fs::write(
            &path,
            format!(
                "#!/bin/sh\necho {tool} \"$@\" >> '{}'\nexit 1\n",
                called.display()
            ),
        )
        .unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    for task in ["setup", "demo", "test"] {
        let output = Command::new(env!("CARGO_BIN_EXE_xtask"))
            .arg(task)
            .env("DEM_NO_INSTALL", "1")
            .env("OCL_ICD_VENDORS", &vendors)
            .env("PATH", &bin)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(output.status.code(), Some(1), "{task}: {stderr}");
        assert!(stderr.contains("DEM_NO_INSTALL"), "{task}: {stderr}");
        assert!(stderr.contains("nothing was installed"), "{task}: {stderr}");
        assert!(
            !stderr.to_lowercase().contains("installing"),
            "{task} claims to install: {stderr}"
        );
        assert!(
            !called.exists(),
            "{task} ran {:?}",
            std::fs::read_to_string(&called)
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
