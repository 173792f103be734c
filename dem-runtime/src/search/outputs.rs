//! What every search kernel reads besides its method's tables, and what both methods write.

use crate::cl::buffer::DeviceBuffer;
use crate::cl::launch::Arg;
use crate::search::lists::ContactListBuffers;

/// Output buffers shared by both methods.
pub(crate) struct Outputs {
    pub(crate) lists: ContactListBuffers,
    pub(crate) potential_n: DeviceBuffer<u32>,
    pub(crate) guards: DeviceBuffer<i32>,
}

/// What every search kernel reads besides its method's tables.
pub(crate) struct SearchInputs<'a> {
    pub(crate) positions: Arg<'a>,
    pub(crate) n: u32,
    pub(crate) cell_size: Arg<'static>,
    pub(crate) skin: Arg<'static>,
    /// The rebuild word: every kernel returns at once while it is 0.
    pub(crate) rebuild: Arg<'a>,
}
