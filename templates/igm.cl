// Infinite grid method (paper Section 3, kernels 1-4). The particles are sorted by bucket with a
// counting sort: the keys are bucket indices below the table size, so one count, one prefix sum
// over the table and one scatter give both the sorted PARTICLE_ID (kernel 2) and the bucket
// bounds (kernel 3): bucket b holds sorted_id[bucket_start[b] .. bucket_start[b + 1]).
// Every kernel of the search returns at once while rebuild[REBUILD_DUE] is 0: in a simulation the skin
// lists stand until a particle or a wall has moved half the skin (templates/solver.cl).

// Zeroes the DEM_TABLE_SIZE + 1 bucket counters before kernel 1 counts into them, four per work
// item (one 16-byte store; the buffer starts at an aligned address), the last few one by one.
{{ self.signature(kernels::IGM_CLEAR_COUNTS) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(g, DEM_TABLE_SIZE / 4u + 1u) {
        const uint first = 4u * g;
        if (DEM_TABLE_SIZE - first >= 3u) {
            ((__global uint4*)bucket_start)[g] = (uint4)(0u);
            continue;
        }
        for (uint b = first; b <= DEM_TABLE_SIZE; ++b) bucket_start[b] = 0u;
    }
}

// Kernel 1: the bucket (hash of the cell) of every particle, counted into its bucket; the count
// before this particle's is its slot within the bucket.
{{ self.signature(kernels::IGM_HASH_PARTICLES) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) {
        const pos4 p = pos_radius[i];
        const uint b = dem_bucket(dem_cell_coord(p.x, cell_size), dem_cell_coord(p.y, cell_size),
                                  dem_cell_coord(p.z, cell_size));
        particle_bucket[i] = b;
        bucket_slot[i] = atomic_inc(&bucket_count[b]);
    }
}

// Kernel 2 (after the prefix sum has turned the counts into bucket starts): every particle id
// goes to its bucket's range. The order within a bucket follows the atomic counts, so it may
// differ between runs; the narrow phase's output does not depend on it.
{{ self.signature(kernels::IGM_SCATTER) }} {
    if (!dem_rebuilding(rebuild)) return;
    DEM_FOR_EACH(i, n) sorted_id[bucket_start[particle_bucket[i]] + bucket_slot[i]] = i;
}

// Kernel 4 (narrow phase), one work item per sorted slot, so that neighbouring work items hold
// particles of the same or nearby buckets. The buckets of the 27 neighbour cells are visited in
// turn; when two cells share a bucket, its particles are tested twice, and a contact is kept
// only from the cell the partner is in (a touching partner is at most one cell away, so that
// cell is among the 27): each contact is found once, without a list of visited buckets.
// It runs twice, as the lists are compact (CSR): a count pass, the prefix sum of the counts into
// each particle's first entry, and a fill pass that writes the partners there. Returns the
// partners found; the first `limit` go to `list` (none in the count pass); *tested counts the
// candidates.
inline uint igm_visit(const uint i, __global const pos4* pos_radius, const pos cell_size,
                      const pos skin, __global const uint* sorted_id,
                      __global const uint* bucket_start, __global uint* list, const uint limit,
                      uint* tested) {
    const pos4 p = pos_radius[i];
    const long cx = dem_cell_coord(p.x, cell_size);
    const long cy = dem_cell_coord(p.y, cell_size);
    const long cz = dem_cell_coord(p.z, cell_size);
    uint found = 0;
    // Not unrolled: NVIDIA's OpenCL compiler (driver 580) once produced a faulting kernel from
    // the unrolled 27-cell loop of an earlier version of this kernel, and with this version the
    // unrolled loop kept the contact-search tests from finishing within 40 s on an H200, where
    // they take 13 s as written (docs/benchmarks.md, call 4).
    #pragma unroll 1
    for (int dz = -1; dz <= 1; ++dz) {
        #pragma unroll 1
        for (int dy = -1; dy <= 1; ++dy) {
            #pragma unroll 1
            for (int dx = -1; dx <= 1; ++dx) {
                const uint b = dem_bucket(cx + dx, cy + dy, cz + dz);
                const uint end = bucket_start[b + 1u];
                for (uint s = bucket_start[b]; s < end; ++s) {
                    const uint j = sorted_id[s];
                    if (j == i) continue;
                    ++*tested;
                    const pos4 q = pos_radius[j];
                    if (dem_within(p, q, skin) && dem_cell_coord(q.x, cell_size) == cx + dx
                        && dem_cell_coord(q.y, cell_size) == cy + dy
                        && dem_cell_coord(q.z, cell_size) == cz + dz) {
                        if (found < limit) list[found] = j;
                        ++found;
                    }
                }
            }
        }
    }
    return found;
}

// Kernel 4, count pass: each particle's partners, into its entry of contact_start.
{{ self.signature(kernels::IGM_NARROW_COUNT) }} {
    __local int group_most;
    if (!dem_rebuilding(rebuild)) return;
    uint most = 0;
    DEM_FOR_EACH(t, n) {
        const uint i = sorted_id[t];
        uint tested = 0;
        const uint found = igm_visit(i, pos_radius, cell_size, skin, sorted_id, bucket_start,
                                     (__global uint*)0, 0u, &tested);
        dem_finish_count(i, n, found, tested, contact_start, potential_n, guards);
        most = max(most, found);
    }
    dem_note_most_listed(most, &group_most, guards);
}

// Kernel 4, fill pass (after the prefix sum): each particle's partners at its first entry,
// sorted; when the lists do not fit their storage, nothing is written and the run freezes.
{{ self.signature(kernels::IGM_NARROW_FILL) }} {
    if (!dem_rebuilding(rebuild)) return;
    if (dem_storage_full(contact_start[n], storage, rebuild, REBUILD_CONTACTS_NEEDED)) return;
    DEM_FOR_EACH(t, n) {
        const uint i = sorted_id[t];
        const uint first = contact_start[i];
        const uint count = contact_start[i + 1u] - first;
        uint tested = 0;
        igm_visit(i, pos_radius, cell_size, skin, sorted_id, bucket_start, contact_ids + first,
                  count, &tested);
        dem_sort_list(contact_ids + first, count);
    }
}
