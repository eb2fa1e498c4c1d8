//! Ask for a cache line in the exclusive state before it is written.
//!
//! When two threads share the particle columns, the pair loop of one reads
//! the positions and velocities of the other's particles near their common
//! boundary, so those lines sit in both caches. The drift that next writes
//! them must first take each line back (an ownership request), and stores
//! wait for that one line at a time: measured here at N = 8000 on two
//! threads, a drift pass went from 17.9 to 30 us when the other thread had
//! read 860 of its particles. `prefetchw` sends the requests ahead of the
//! stores, so that they overlap (19.2 us in the same test).
//!
//! The one other module allowed `unsafe` code: the instruction is inline
//! assembly. It has no effect on memory or results, only on timing, and
//! never faults (an address past the column's end is harmless). On other
//! architectures it is nothing.
#![allow(unsafe_code)]

/// Prefetch the line holding `column[index]` for writing (`index` may lie
/// past the end).
#[inline(always)]
pub fn for_write<T>(column: &[T], index: usize) {
    let address = column.as_ptr().wrapping_add(index);
    #[cfg(target_arch = "x86_64")]
    // SAFETY: `prefetchw` only hints the cache; it reads and writes nothing
    // the program sees and does not fault on any address.
    unsafe {
        std::arch::asm!(
            "prefetchw [{a}]",
            a = in(reg) address,
            options(nostack, preserves_flags, readonly)
        );
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = address;
}
