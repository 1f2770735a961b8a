//! Lane arrays updated with plain vector stores, for the SIMD block loops.
//!
//! Written lane by lane as `a[l] = if m { x } else { a[l] }`, as
//! `a[l] = a[l].min(x)`, `a[l] += m as u32` or `a[l] |= m`, a lane loop
//! reads `a` and writes it back, and LLVM makes that write conditional: a
//! masked store. On AVX2 a masked vector store is `vmaskmov`, which AMD's
//! Zen 1 to 3 run as microcode (12 cycles each, where a blend and a plain
//! store take about two). The old values read through [`snapshot`] are
//! opaque to the optimiser, so it cannot tell that a lane keeps what the
//! array held: the write stays a plain store of the whole vector and the
//! choice a blend. (A compiler fence is not enough: LLVM sees through it
//! for arrays on the stack.) A lane loop's conditions are combined with `&`
//! and `|`, not `&&` and `||`: a short-circuit is a branch, and the
//! vectoriser predicates what follows it with masked loads and stores.
//! The values are the same either way; `tests/disassembly.rs` checks that
//! no block kernel has a masked store.

/// `v` as it is now, opaque to the optimiser: a lane loop that then writes
/// `a[l] = if m { x } else { old[l] }` with `old` from here stores every
/// lane plainly (see the module's text).
#[inline(always)]
pub(crate) fn snapshot<T>(v: T) -> T {
    std::hint::black_box(v)
}

/// Sets every lane of `a` to `f(l, a[l])` with plain stores.
#[inline(always)]
pub(crate) fn update_lanes<T: Copy, const L: usize>(
    a: &mut [T; L],
    mut f: impl FnMut(usize, T) -> T,
) {
    let old = snapshot(*a);
    for (l, v) in a.iter_mut().enumerate() {
        *v = f(l, old[l]);
    }
}

/// Sets lane l of `a` to `new[l]` where `take[l]`, with plain stores.
#[inline(always)]
pub(crate) fn blend_lanes<T: Copy, const L: usize>(a: &mut [T; L], take: &[bool; L], new: &[T; L]) {
    update_lanes(a, |l, old| if take[l] { new[l] } else { old });
}
