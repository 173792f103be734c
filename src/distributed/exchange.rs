//! What the ranks exchange: particles migrating to their owners, the ghost layer, and the
//! contact pairs of the distributed set.

use bytemuck::{Pod, Zeroable};
use dem_runtime::{ContactSearch, Device, Positions, Result, SearchOptions};

use crate::distributed::collective::Collective;
use crate::distributed::decomposition::Decomposition;

/// A particle as the ranks exchange it: its global id and state (96 bytes, no padding).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Record {
    /// The particle's id in the whole simulation.
    pub id: u64,
    /// Its material (an index into the scene's materials).
    pub material: u64,
    /// Centre in m.
    pub position: [f64; 3],
    /// Radius in m.
    pub radius: f64,
    /// Velocity in m/s.
    pub velocity: [f64; 3],
    /// Angular velocity in rad/s.
    pub angular_velocity: [f64; 3],
}

/// Sends `records[i]` to each rank of `destinations(record)` and returns what this rank got,
/// sorted by id (the same order whatever the ranks' order of sending).
fn send_to(
    records: &[Record],
    comm: &impl Collective,
    mut destinations: impl FnMut(&Record) -> Vec<usize>,
) -> Vec<Record> {
    let mut outgoing: Vec<Vec<Record>> = vec![Vec::new(); comm.size()];
    for r in records {
        for q in destinations(r) {
            outgoing[q].push(*r);
        }
    }
    let send = outgoing
        .into_iter()
        .map(|v| bytemuck::cast_slice::<Record, u8>(&v).to_vec())
        .collect();
    let mut received: Vec<Record> = comm
        .all_to_all(send)
        .iter()
        .flat_map(|bytes| bytemuck::pod_collect_to_vec::<u8, Record>(bytes))
        .collect();
    received.sort_by_key(|r| r.id);
    received
}

/// Every record sent to the rank owning its position; returns this rank's particles, sorted by
/// id. Collective.
pub fn migrate(
    records: &[Record],
    decomposition: &Decomposition,
    comm: &impl Collective,
) -> Vec<Record> {
    send_to(records, comm, |r| vec![decomposition.owner(r.position)])
}

/// The ghosts of this rank: the particles of other ranks within `reach` of its region (`owned`
/// are this rank's particles, all in its region), sorted by id. `reach` must be at least the
/// contact reach, the largest diameter plus the skin. Collective.
pub fn ghosts(
    owned: &[Record],
    decomposition: &Decomposition,
    reach: f64,
    comm: &impl Collective,
) -> Vec<Record> {
    let me = comm.rank();
    send_to(owned, comm, |r| {
        decomposition.within_reach(r.position, reach, me)
    })
}

/// This rank's share of the contact pairs of the distributed set, by global id `(a, b)` with
/// `a < b`, sorted: the pairs the contact search (`options`, on `device`) finds among the owned
/// particles and their ghosts, each kept on the rank owning its lower id, so that over all ranks
/// every pair appears once. Not collective.
///
/// # Errors
/// The contact search's (device, guards).
pub fn contact_pairs(
    owned: &[Record],
    ghosts: &[Record],
    device: &Device,
    options: &SearchOptions,
) -> Result<Vec<(u64, u64)>> {
    let all: Vec<&Record> = owned.iter().chain(ghosts).collect();
    if all.is_empty() {
        return Ok(Vec::new());
    }
    let centres: Vec<[f64; 3]> = all.iter().map(|r| r.position).collect();
    let radii: Vec<f64> = all.iter().map(|r| r.radius).collect();
    let positions = Positions::upload(device, options.precision, &centres, &radii)?;
    let mut search = ContactSearch::new(device, options, &positions)?;
    search.run(&positions)?;
    search.check()?;
    let lists = search.contacts()?;
    let mut pairs = Vec::new();
    for (i, a) in owned.iter().enumerate() {
        for &j in lists.of(i) {
            let b = all[j as usize];
            if a.id < b.id {
                pairs.push((a.id, b.id));
            }
        }
    }
    pairs.sort_unstable();
    Ok(pairs)
}
