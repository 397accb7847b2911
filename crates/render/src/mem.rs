//! Memory for the large, randomly read tables of a render (BVH nodes and triangles,
//! environment maps and their sampling tables).

/// A copy of `src` in memory the kernel is asked to back with transparent huge pages
/// (`madvise(MADV_HUGEPAGE)` before the pages are first touched); elsewhere a plain copy.
pub(crate) fn huge_page_copy<T: Copy>(src: &[T]) -> Vec<T> {
    huge_page_collect(src.len(), src.iter().copied())
}

/// The `len` items of `items` collected into memory backed by transparent huge pages, as
/// [`huge_page_copy`] does (without a copy in ordinary memory first).
pub(crate) fn huge_page_collect<T>(len: usize, items: impl Iterator<Item = T>) -> Vec<T> {
    let mut v = huge_page_vec(len);
    v.extend(items);
    v
}

/// An empty vector with room for `capacity` items in memory the kernel is asked to back with
/// transparent huge pages (pushing up to `capacity` items never moves it).
pub(crate) fn huge_page_vec<T>(capacity: usize) -> Vec<T> {
    const HUGE: usize = 2 << 20;
    let mut v: Vec<T> = Vec::with_capacity(capacity);
    let bytes = capacity * std::mem::size_of::<T>();
    #[cfg(target_os = "linux")]
    if bytes >= 2 * HUGE {
        let start = v.as_mut_ptr() as usize;
        let aligned = start.next_multiple_of(HUGE);
        let end = (start + bytes) & !(HUGE - 1);
        if end > aligned {
            // SAFETY: the range lies inside the vector's own, still unused allocation; the
            // advice only changes how the kernel backs those pages, never their contents.
            unsafe {
                libc::madvise(aligned as *mut libc::c_void, end - aligned, libc::MADV_HUGEPAGE);
            }
        }
    }
    let _ = (bytes, HUGE);
    v
}

/// Asks the CPU to start loading the cache line holding `x` (a hint: no effect on results).
/// Used where an address is known well before its value is needed, so that the load of a
/// large, randomly read table overlaps other work (a shadow ray's traversal).
#[inline(always)]
pub(crate) fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: a prefetch never faults and does not change memory; `x` is a valid reference.
    unsafe {
        std::arch::x86_64::_mm_prefetch(x as *const T as *const i8, std::arch::x86_64::_MM_HINT_T0);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = x;
}

/// [`prefetch`] of every cache line `x` spans.
#[inline(always)]
pub(crate) fn prefetch_lines<T>(x: &T) {
    let base = x as *const T as *const u8;
    for offset in (0..std::mem::size_of::<T>()).step_by(64) {
        // SAFETY: the pointer stays inside `x`.
        prefetch(unsafe { &*base.add(offset) });
    }
}
