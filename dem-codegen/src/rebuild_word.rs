//! The rebuild word of the skin lists: a small `uint` buffer that the device kernels and the
//! host share. Its word indices are named once here; the prelude gets them as `REBUILD_*`
//! defines (`render_rebuild_defines`), the runtime reads and writes the buffer with the same
//! constants.

/// The lists are rebuilt in this step (raised by the drift and the wall motion).
pub const DUE: usize = 0;
/// Rebuilds counted.
pub const REBUILDS: usize = 1;
/// The lists outgrew their storage: no kernel runs until the host has grown it.
pub const FROZEN: usize = 2;
/// The contact-list entries the frozen rebuild needed.
pub const CONTACTS_NEEDED: usize = 3;
/// Steps whose lists were complete.
pub const STEPS: usize = 4;
/// The wall-list entries the frozen rebuild needed.
pub const WALLS_NEEDED: usize = 5;
/// Which of the two spring buffers (0: `springs_a`, 1: `springs_b`) holds the current
/// tangential springs; the other receives the next ones (flipped by `dem_end_rebuild`).
pub const SPRINGS: usize = 6;
/// The particles were renumbered into cell order in this step (set by `dem_reorder_begin`,
/// cleared by `dem_end_rebuild`): the remaps read the saved lists through the new order.
pub const REORDERED: usize = 7;
/// Words of the buffer.
pub const WORDS: usize = 8;

/// Each word's define name and index, in index order.
const DEFINES: [(&str, usize); 8] = [
    ("REBUILD_DUE", DUE),
    ("REBUILD_COUNT", REBUILDS),
    ("REBUILD_FROZEN", FROZEN),
    ("REBUILD_CONTACTS_NEEDED", CONTACTS_NEEDED),
    ("REBUILD_STEPS", STEPS),
    ("REBUILD_WALLS_NEEDED", WALLS_NEEDED),
    ("REBUILD_SPRINGS", SPRINGS),
    ("REBUILD_REORDERED", REORDERED),
];

/// The prelude's `#define REBUILD_* <index>u` lines.
pub(crate) fn render_rebuild_defines() -> String {
    DEFINES
        .iter()
        .map(|(name, index)| format!("#define {name} {index}u"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_word_has_one_define_within_the_buffer() {
        let text = render_rebuild_defines();
        assert!(text.contains("#define REBUILD_FROZEN 2u"));
        let mut indices: Vec<usize> = DEFINES.iter().map(|d| d.1).collect();
        indices.dedup();
        assert_eq!(indices, (0..DEFINES.len()).collect::<Vec<_>>());
        assert!(DEFINES.len() <= WORDS);
    }
}
