//! Fallible allocation for buffers whose size comes from input (a tour, a graph file, a caller's arrays): a
//! request the allocator refuses is a [`CoreError::OutOfMemory`] the caller can report, never an abort of the
//! whole process (the Rust default, which would take a Python interpreter down with it).

use crate::error::{CoreError, Result};

fn refused<T>(len: usize, what: &str) -> CoreError {
    let bytes = (len as u128) * std::mem::size_of::<T>() as u128;
    CoreError::OutOfMemory(format!("cannot allocate {bytes} bytes for {what} ({len} values)"))
}

/// An empty vector with room for `len` values.
pub fn try_with_capacity<T>(len: usize, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| refused::<T>(len, what))?;
    Ok(v)
}

/// `len` copies of `value`.
pub fn try_filled<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(len, what)?;
    v.resize(len, value);
    Ok(v)
}

/// `len` default values (zeros for numbers).
pub fn try_zeroed<T: Clone + Default>(len: usize, what: &str) -> Result<Vec<T>> {
    try_filled(len, T::default(), what)
}

/// A copy of `src`.
pub fn try_copy<T: Clone>(src: &[T], what: &str) -> Result<Vec<T>> {
    let mut v = try_with_capacity(src.len(), what)?;
    v.extend_from_slice(src);
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_requests_are_errors_not_aborts() {
        // More than the address space: refused by `try_reserve` before the allocator is asked.
        let err = try_zeroed::<f32>(usize::MAX / 2, "a test buffer").unwrap_err();
        assert!(matches!(&err, CoreError::OutOfMemory(m) if m.contains("a test buffer")), "{err:?}");
        // Large but representable: refused by the allocator (no machine has an exabyte). `black_box` keeps the
        // optimiser from deleting the unused allocation, and with it the failure.
        assert!(std::hint::black_box(try_zeroed::<u8>(std::hint::black_box(1 << 60), "an exabyte")).is_err());
        assert_eq!(try_copy(&[1, 2, 3], "three").unwrap(), vec![1, 2, 3]);
    }
}
