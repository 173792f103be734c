//! The scenario programs over MPI ranks (issue 17): the hopper fill, its discharge and the
//! avalanche run by the examples' command line (`dem::scenarios::cli::main_over`, what `hopper`
//! and `avalanche` do under `mpirun`), against the same command line on one process
//! (`Prepared::execute`, rank 0).
//!
//! Checked on every rank count (`cargo xtask test`: 1, 2 and 4 ranks):
//! * the CSV: the same times, contacts, largest speeds and fronts, exactly; the kinetic energy
//!   to 1e-12 relative (summed over the ranks in another order);
//! * the final checkpoint: every particle's state equal to the one-process run's, bit for bit
//!   (the discharge's too: its changed walls reach every rank with the checkpoint);
//! * the ParaView series: one `.pvtp` per frame naming one piece per rank, the pieces holding
//!   every particle once (by the `id` array);
//! * a run stopped half-way and resumed over the ranks ends in the same state, with the same
//!   rows and frames;
//! * a bad option stops every rank with status 1.
//!
//! The one-process run is the same command line with `--reorder-interval 0` (the run over ranks
//! is the single-rank run without renumbering, bit for bit).

use std::path::{Path, PathBuf};

use clap::Parser;
use dem::distributed::{Collective, Mpi};
use dem::runtime::{Checkpoint, DemError, HostMemory};
use dem::scenarios::cli::{self, AvalancheCli, HopperCli};

/// The hopper fill of about 1500 grains (3.5 cm, the demo's grains doubled) for 0.03 s.
const FILL: [&str; 8] = [
    "hopper",
    "fill",
    "--radius",
    "0.035",
    "--reorder-interval",
    "0",
    "--quiet",
    "--png",
];

/// A small avalanche (1000 grains) for 0.03 s.
const AVALANCHE: [&str; 6] = [
    "avalanche",
    "--count",
    "1000",
    "--reorder-interval",
    "0",
    "--quiet",
];

fn with(base: &[&str], more: &[&str]) -> Vec<String> {
    base.iter().chain(more).map(|s| s.to_string()).collect()
}

/// The command line of the hopper (`hopper`) or the avalanche example, prepared.
fn prepare(args: &[String], hopper: bool) -> Result<cli::Prepared, DemError> {
    let host = HostMemory::detect();
    match hopper {
        true => HopperCli::try_parse_from(args)
            .expect("arguments")
            .prepare(&host),
        false => AvalancheCli::try_parse_from(args)
            .expect("arguments")
            .prepare(&host),
    }
}

/// The command line run over every rank; returns the exit status (the same on every rank).
fn over_ranks(comm: &Mpi, args: &[String], hopper: bool) -> i32 {
    cli::main_over(prepare(args, hopper), comm)
}

/// The command line run on this process alone (rank 0 only).
fn one_process(args: &[String], hopper: bool) {
    prepare(args, hopper)
        .and_then(|p| p.execute())
        .expect("the one-process run");
}

/// The CSV's rows: time, kinetic energy, contacts, front position, max speed (as text where
/// they must be equal).
fn rows(path: &Path) -> Vec<(String, f64, String, String, String)> {
    let text = std::fs::read_to_string(path).expect("the CSV");
    text.lines()
        .skip(1)
        .map(|line| {
            let c: Vec<&str> = line.split(',').collect();
            (
                c[0].to_string(),
                c[1].parse().expect("kinetic energy"),
                c[2].to_string(),
                format!("{},{}", c[4], c[6]),
                c[7].to_string(),
            )
        })
        .collect()
}

fn same_rows(ranks: &Path, alone: &Path) {
    compare_rows(rows(ranks), rows(alone));
}

/// A resumed run's rows: the straight run's, and the row where it was resumed (written at the
/// end of the first part and again at the start of the second).
fn same_rows_resumed(resumed: &Path, alone: &Path) {
    let (mut a, b) = (rows(resumed), rows(alone));
    let all = a.len();
    a.retain(|row| b.iter().any(|other| other.0 == row.0));
    assert_eq!(a.len() + 1, all, "one row at the restart");
    compare_rows(a, b);
}

fn compare_rows(
    a: Vec<(String, f64, String, String, String)>,
    b: Vec<(String, f64, String, String, String)>,
) {
    assert_eq!(a.len(), b.len(), "rows");
    assert!(a.len() >= 3, "{} rows only", a.len());
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(
            (&x.0, &x.2, &x.3, &x.4),
            (&y.0, &y.2, &y.3, &y.4),
            "time, contacts, sample, max speed"
        );
        let scale = y.1.abs().max(1e-300);
        assert!(
            (x.1 - y.1).abs() <= 1e-12 * scale,
            "kinetic energy {} against {}",
            x.1,
            y.1
        );
    }
}

/// Every particle of two checkpoints, bit for bit.
fn same_state(ranks: &Path, alone: &Path) {
    let (a, b) = (
        Checkpoint::read(ranks).expect("the ranks' checkpoint"),
        Checkpoint::read(alone).expect("the one-process checkpoint"),
    );
    assert_eq!(a.steps, b.steps);
    let (pa, pb) = (a.pieces(), b.pieces());
    assert_eq!(pa.len(), pb.len());
    for (k, (x, y)) in pa.iter().zip(&pb).enumerate() {
        assert_eq!(x.particle, y.particle, "particle {k}");
        assert_eq!(
            x.wall_contacts, y.wall_contacts,
            "particle {k}'s wall contacts"
        );
    }
}

/// The `file` attributes of the `.pvd`'s particle entries (part 0).
fn particle_files(pvd: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(pvd).expect("the .pvd");
    text.lines()
        .filter(|l| l.contains("part=\"0\""))
        .map(|l| {
            let start = l.find("file=\"").expect("file") + 6;
            l[start..start + l[start..].find('"').expect("quote")].to_string()
        })
        .collect()
}

/// The `id` array of a piece written by `write_particles_piece` (appended raw data, a UInt64
/// length before each array).
fn piece_ids(path: &Path) -> Vec<u32> {
    let bytes = std::fs::read(path).expect("a piece");
    let text = String::from_utf8_lossy(&bytes);
    let header = text.find("Name=\"id\"").expect("the id array");
    let offset_at = header + text[header..].find("offset=\"").expect("offset") + 8;
    let offset: usize = text[offset_at..offset_at + text[offset_at..].find('"').expect("quote")]
        .parse()
        .expect("offset");
    let data = text
        .find("<AppendedData encoding=\"raw\">\n_")
        .expect("data")
        + 31;
    let at = data + offset;
    let len = u64::from_le_bytes(bytes[at..at + 8].try_into().expect("length")) as usize;
    bytes[at + 8..at + 8 + len]
        .chunks_exact(4)
        .map(|w| u32::from_le_bytes(w.try_into().expect("id")))
        .collect()
}

/// Every frame of the series over `ranks` ranks: a `.pvtp` naming one piece per rank, the pieces
/// holding every particle once; as many frames as the one-process run's and `restarts` (a
/// resumed run writes a frame at its start and the first part one at its end).
fn same_frames(dir: &Path, alone: &Path, ranks: usize, particles: usize, restarts: usize) {
    let frames = particle_files(&dir.join("fill.pvd"));
    assert_eq!(
        frames.len(),
        particle_files(&alone.join("fill.pvd")).len() + restarts
    );
    for frame in &frames {
        assert!(frame.ends_with(".pvtp"), "{frame}");
        let index = std::fs::read_to_string(dir.join(frame)).expect("the .pvtp");
        let pieces: Vec<&str> = index
            .lines()
            .filter_map(|l| l.strip_prefix("<Piece Source=\"")?.strip_suffix("\"/>"))
            .collect();
        assert_eq!(pieces.len(), ranks, "{frame}");
        let mut ids: Vec<u32> = pieces
            .iter()
            .flat_map(|p| piece_ids(&dir.join(p)))
            .collect();
        ids.sort_unstable();
        assert_eq!(ids, (0..particles as u32).collect::<Vec<_>>(), "{frame}");
    }
}

fn fill_case(comm: &Mpi, root: &Path) {
    let (ranks, alone, resumed) = (root.join("ranks"), root.join("alone"), root.join("resumed"));
    let out = |dir: &PathBuf, end: &str| {
        with(
            &FILL,
            &[
                "--end-time",
                end,
                "--output-interval",
                "0.005",
                "--out",
                dir.to_str().expect("path"),
            ],
        )
    };
    assert_eq!(over_ranks(comm, &out(&ranks, "0.03"), true), 0);
    // Stopped half-way and resumed, both over the ranks.
    assert_eq!(over_ranks(comm, &out(&resumed, "0.015"), true), 0);
    let mut resume = out(&resumed, "0.03");
    let checkpoint = resumed.join("fill.ckpt");
    resume.extend(["--resume".into(), checkpoint.display().to_string()]);
    assert_eq!(over_ranks(comm, &resume, true), 0);
    // The discharge from the fill's checkpoint: the gate removed, the box added on every rank.
    let discharge = |dir: &PathBuf| {
        let from = ranks.join("fill.ckpt");
        let from = from.to_str().expect("path");
        let out = dir.to_str().expect("path");
        with(
            &["hopper", "discharge", "--from", from, "--duration", "0.01"],
            &["--reorder-interval", "0", "--quiet", "--no-vtk"],
        )
        .into_iter()
        .chain(["--output-interval", "0.005", "--out", out].map(String::from))
        .collect::<Vec<_>>()
    };
    let (discharge_ranks, discharge_alone) = (root.join("discharge"), root.join("discharge-1"));
    assert_eq!(over_ranks(comm, &discharge(&discharge_ranks), true), 0);
    if comm.rank() == 0 {
        one_process(&discharge(&discharge_alone), true);
        same_rows(
            &discharge_ranks.join("discharge.csv"),
            &discharge_alone.join("discharge.csv"),
        );
        same_state(
            &discharge_ranks.join("discharge.ckpt"),
            &discharge_alone.join("discharge.ckpt"),
        );
        one_process(&out(&alone, "0.03"), true);
        same_rows(&ranks.join("fill.csv"), &alone.join("fill.csv"));
        same_rows_resumed(&resumed.join("fill.csv"), &alone.join("fill.csv"));
        same_state(&ranks.join("fill.ckpt"), &alone.join("fill.ckpt"));
        same_state(&resumed.join("fill.ckpt"), &alone.join("fill.ckpt"));
        let particles = Checkpoint::read(&alone.join("fill.ckpt"))
            .expect("checkpoint")
            .pieces()
            .len();
        same_frames(&ranks, &alone, comm.size(), particles, 0);
        same_frames(&resumed, &alone, comm.size(), particles, 1);
        assert!(ranks.join("fill.png").is_file(), "the picture");
    }
}

fn avalanche_case(comm: &Mpi, root: &Path) {
    let (ranks, alone) = (root.join("avalanche-ranks"), root.join("avalanche-alone"));
    let out = |dir: &PathBuf| {
        with(
            &AVALANCHE,
            &[
                "--end-time",
                "0.03",
                "--output-interval",
                "0.01",
                "--no-vtk",
                "--out",
                dir.to_str().expect("path"),
            ],
        )
    };
    assert_eq!(over_ranks(comm, &out(&ranks), false), 0);
    if comm.rank() == 0 {
        one_process(&out(&alone), false);
        same_rows(&ranks.join("avalanche.csv"), &alone.join("avalanche.csv"));
        same_state(&ranks.join("avalanche.ckpt"), &alone.join("avalanche.ckpt"));
    }
}

fn bad_option_case(comm: &Mpi, root: &Path) {
    let args = with(
        &FILL,
        &[
            "--output-interval",
            "-1",
            "--out",
            root.join("bad").to_str().expect("path"),
        ],
    );
    assert_eq!(over_ranks(comm, &args, true), 1);
}

fn main() {
    let comm = Mpi::initialize().expect("MPI initialised once");
    // One folder for every rank: rank 0's name.
    let name = std::env::temp_dir().join(format!(
        "dem-mpi-scenarios-{}-{}",
        comm.size(),
        std::process::id()
    ));
    let shared = comm.broadcast_from(0, name.display().to_string().into_bytes());
    let root = PathBuf::from(String::from_utf8(shared).expect("a path"));
    fill_case(&comm, &root);
    avalanche_case(&comm, &root);
    bad_option_case(&comm, &root);
    if comm.rank() == 0 {
        let _ = std::fs::remove_dir_all(&root);
        println!("mpi_scenarios: every case passed on {} ranks", comm.size());
    }
}
