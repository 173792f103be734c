//! A run's output folder: the files of a series found in it, and what a new run does with those
//! of an earlier run (refuse them, remove them, or continue them).

use std::path::Path;

use dem_runtime::{DemError, Result};

/// Extensions of a series' own files (`<name>.<ext>`).
const SERIES_FILES: [&str; 4] = ["csv", "ckpt", "pvd", "png"];

/// Whether `file` is a file that a run of series `name` writes: `<name>.csv`, `<name>.ckpt`,
/// `<name>.pvd`, `<name>.png`, `<name>_particles_<digits>.vtp`, `<name>_walls_<digits>.vtp`, a
/// run over ranks' `<name>_particles_<digits>.pvtp` and `<name>_particles_<digits>_<digits>.vtp`, or
/// the temporary file of an atomic write of one of them (`.<file>.tmp<digits>`, left by a crash).
pub fn is_run_file(file: &str, name: &str) -> bool {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let file = match file.strip_prefix('.').and_then(|f| f.rsplit_once(".tmp")) {
        Some((inner, pid)) if digits(pid) => inner,
        _ => file,
    };
    let Some(rest) = file.strip_prefix(name) else {
        return false;
    };
    if let Some(ext) = rest.strip_prefix('.') {
        return SERIES_FILES.contains(&ext);
    }
    frame_of(rest).is_some()
}

/// The frame number of a frame's file of a series, from what follows the series' name:
/// `_particles_<frame>.vtp`, `_walls_<frame>.vtp`, and a run over ranks' `.pvtp` and pieces,
/// `_particles_<frame>.pvtp` and `_particles_<frame>_<rank>.vtp`.
fn frame_of(rest: &str) -> Option<usize> {
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let number = |s: &str| s.parse::<usize>().ok().filter(|_| digits(s));
    if let Some(frame) = rest
        .strip_prefix("_walls_")
        .and_then(|r| r.strip_suffix(".vtp"))
    {
        return number(frame);
    }
    let particles = rest.strip_prefix("_particles_")?;
    if let Some(frame) = particles.strip_suffix(".pvtp") {
        return number(frame);
    }
    let file = particles.strip_suffix(".vtp")?;
    match file.split_once('_') {
        Some((frame, rank)) if digits(rank) => number(frame),
        Some(_) => None,
        None => number(file),
    }
}

/// The files of series `name` in `folder` ([`is_run_file`]), sorted; none when the folder does
/// not exist.
///
/// # Errors
/// [`DemError::OutputIsFile`] when `folder` (or a folder above it) is a file;
/// [`DemError::Io`] when it cannot be read.
pub fn run_files(folder: &Path, name: &str) -> Result<Vec<String>> {
    if let Some(file) = folder.ancestors().find(|a| a.is_file()) {
        return Err(DemError::OutputIsFile {
            folder: folder.display().to_string(),
            path: file.display().to_string(),
        });
    }
    if !folder.exists() {
        return Ok(Vec::new());
    }
    let io = |e| DemError::Io {
        path: folder.display().to_string(),
        source: e,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(folder).map_err(io)? {
        let entry = entry.map_err(io)?;
        let is_file = entry.file_type().map_err(io)?.is_file();
        if let Some(file) = entry.file_name().to_str()
            && is_file
            && is_run_file(file, name)
        {
            files.push(file.to_string());
        }
    }
    files.sort();
    Ok(files)
}

/// Checks `folder` as the output of a run of series `name`, changing nothing: it must not be a
/// file, and it may hold an earlier run of the series only when the new run continues it
/// (`resume`) or replaces it (`overwrite`). Files of other series and unrelated files are left
/// alone and do not count.
///
/// # Errors
/// [`DemError::OutputIsFile`]; [`DemError::RunExists`] naming the earlier run's files;
/// [`DemError::InvalidInput`] for `resume` and `overwrite` together; [`DemError::Io`].
pub fn check_output(folder: &Path, name: &str, resume: bool, overwrite: bool) -> Result<()> {
    if resume && overwrite {
        return Err(DemError::InvalidInput {
            field: "overwrite".into(),
            value: "true".into(),
            limit: "a run either continues the earlier run in its folder (resume) or replaces it"
                .into(),
        });
    }
    let files = run_files(folder, name)?;
    if files.is_empty() || resume || overwrite {
        return Ok(());
    }
    Err(DemError::RunExists {
        folder: folder.display().to_string(),
        name: name.to_string(),
        files,
    })
}

/// [`check_output`], then, with `overwrite`, removes the earlier run's files (only those of
/// [`is_run_file`]); returns the files removed.
///
/// # Errors
/// Those of [`check_output`]; [`DemError::Io`] when a file cannot be removed.
pub fn prepare_output(
    folder: &Path,
    name: &str,
    resume: bool,
    overwrite: bool,
) -> Result<Vec<String>> {
    check_output(folder, name, resume, overwrite)?;
    if !overwrite {
        return Ok(Vec::new());
    }
    let files = run_files(folder, name)?;
    for file in &files {
        remove(&folder.join(file))?;
    }
    Ok(files)
}

/// Removes the frames of series `name` numbered above `kept` (after a resumed series kept its
/// first `kept`: later ones belong to the earlier run's state after the restart) and its picture
/// (of a state the resumed run goes past).
///
/// # Errors
/// [`DemError::Io`] when a file cannot be removed.
pub(crate) fn remove_stale(folder: &Path, name: &str, kept: usize) -> Result<()> {
    for file in run_files(folder, name)? {
        let frame = file.strip_prefix(name).and_then(frame_of);
        let stale = match frame {
            Some(k) => k > kept,
            None => file == format!("{name}.png"),
        };
        if stale {
            remove(&folder.join(&file))?;
        }
    }
    Ok(())
}

fn remove(path: &Path) -> Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(DemError::Io {
            path: path.display().to_string(),
            source: e,
        }),
        _ => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_files_are_recognised_by_name() {
        for file in [
            "fill.csv",
            "fill.ckpt",
            "fill.pvd",
            "fill.png",
            "fill_particles_000001.vtp",
            "fill_walls_012345.vtp",
            "fill_particles_000003.pvtp",
            "fill_particles_000003_0001.vtp",
            ".fill.ckpt.tmp4242",
            ".fill_particles_000002.vtp.tmp7",
        ] {
            assert!(is_run_file(file, "fill"), "{file}");
        }
        for file in [
            "fill.txt",
            "fill",
            "fillx.csv",
            "discharge.csv",
            "fill_particles_.vtp",
            "fill_particles_00a1.vtp",
            "fill_mesh_000001.vtp",
            "fill_particles_000003_.vtp",
            "fill_particles_000003_0a.vtp",
            "fill_walls_000003.pvtp",
            "fill_particles_000003_0001.pvtp",
            ".fill.ckpt.tmp",
            "notes.md",
            "fill.csv.bak",
        ] {
            assert!(!is_run_file(file, "fill"), "{file}");
        }
    }
}
