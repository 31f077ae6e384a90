//! The one way a readback buffer is mapped: [`MapFlag`] starts
//! `map_async` and tells, without waiting, whether the mapping finished.
//! The pass timings, the compute job, the GPU's occlusion counts and the
//! captures each keep their own buffers and decide when to poll (only a
//! capture waits); this is what they share.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};

const FREE: u8 = 0;
const MAPPING: u8 = 1;
const MAPPED: u8 = 2;
const FAILED: u8 = 3;

/// Where a buffer's mapping stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapState {
    /// Not mapped, nothing asked: the buffer may be copied into.
    Free,
    /// `map_async` called; the device has not said yet.
    Mapping,
    /// Mapped: read it, then [`MapFlag::unmap`].
    Mapped,
    /// The mapping failed: [`MapFlag::release`] it.
    Failed,
}

/// The state of one buffer's mapping, set by `map_async`'s callback (not
/// `Clone`: one flag follows one buffer).
#[derive(Debug, Default)]
pub struct MapFlag(Arc<AtomicU8>);

impl MapFlag {
    /// Asks for `buffer` (the one this flag follows) to be mapped for reading.
    pub fn start(&self, buffer: &wgpu::Buffer) {
        self.0.store(MAPPING, Ordering::Release);
        let flag = self.0.clone();
        buffer.map_async(wgpu::MapMode::Read, .., move |r| {
            flag.store(if r.is_ok() { MAPPED } else { FAILED }, Ordering::Release);
        });
    }

    /// Where the mapping stands now.
    pub fn state(&self) -> MapState {
        match self.0.load(Ordering::Acquire) {
            FREE => MapState::Free,
            MAPPING => MapState::Mapping,
            MAPPED => MapState::Mapped,
            _ => MapState::Failed,
        }
    }

    /// Unmaps `buffer` after it was read: free again.
    pub fn unmap(&self, buffer: &wgpu::Buffer) {
        buffer.unmap();
        self.release();
    }

    /// Free again, after a failed mapping (or one unmapped by the caller).
    pub fn release(&self) {
        self.0.store(FREE, Ordering::Release);
    }
}
