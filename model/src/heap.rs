//! Training keeps its large buffers on the heap instead of mapping them afresh each step.
//!
//! Why: a paper-size training step allocates and frees a few gigabytes in buffers of 30 to
//! 200 MB (gate pre-activations, the cached cell states, gradients, candle's intermediate
//! tensors). glibc serves every allocation above its mmap threshold (at most 32 MB) with a
//! fresh mapping and unmaps it on free, so every step page-faulted, zeroed and unmapped those
//! pages again, a large share of a step spent in the kernel (the bench `speed` shows the
//! difference: run it with and without the guard). While a
//! [`KeepLargeBuffers`] guard lives, glibc serves large requests from the heap and does not
//! trim freed memory, so the next step reuses it. When the last guard drops, the defaults
//! come back and the next free returns the memory to the system. Elsewhere (other C
//! libraries, other systems) the guard does nothing.

use std::sync::Mutex;

/// How many guards are alive: trainings may run side by side, and only the last one to end
/// restores the allocator.
static ALIVE: Mutex<usize> = Mutex::new(0);

/// See the module documentation.
pub struct KeepLargeBuffers(());

impl KeepLargeBuffers {
    pub fn new() -> KeepLargeBuffers {
        let mut alive = ALIVE.lock().unwrap_or_else(|e| e.into_inner());
        if *alive == 0 {
            set(true);
        }
        *alive += 1;
        KeepLargeBuffers(())
    }
}

impl Default for KeepLargeBuffers {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for KeepLargeBuffers {
    fn drop(&mut self) {
        let mut alive = ALIVE.lock().unwrap_or_else(|e| e.into_inner());
        *alive = alive.saturating_sub(1);
        if *alive == 0 {
            set(false);
        }
    }
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn set(keep: bool) {
    // glibc's documented defaults: up to 65536 mappings, trim above 128 KiB free at the top.
    let (mmap_max, trim) = if keep {
        (0, libc::c_int::MAX)
    } else {
        (65536, 128 * 1024)
    };
    // SAFETY: mallopt only changes allocator parameters (under the allocator's own lock); a
    // refused value (return 0) leaves the previous one, which is still correct, only slower.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, mmap_max);
        libc::mallopt(libc::M_TRIM_THRESHOLD, trim);
    }
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn set(_keep: bool) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guards_nest_and_large_buffers_still_allocate() {
        let outer = KeepLargeBuffers::new();
        {
            let _inner = KeepLargeBuffers::new();
            let v = vec![1.0f32; 40 << 20];
            assert_eq!(v[v.len() - 1], 1.0);
            // other tests of this binary may hold guards too: at least these two are counted
            assert!(*ALIVE.lock().unwrap() >= 2);
        }
        assert!(*ALIVE.lock().unwrap() >= 1);
        drop(outer);
        let v = vec![2.0f32; 40 << 20];
        assert_eq!(v[0], 2.0);
    }
}
