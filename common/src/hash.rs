//! FNV-1a (Fowler, Noll and Vo), the one hash behind names and seeds that must not change
//! between builds or platforms (std's `DefaultHasher` promises neither): the 32-bit one
//! shortens a long run or trial name to a key chunk (`bus::name_hash`), the 64-bit one
//! spreads an actor's id into its episode seeds (`actor::episode_seed`). Every trial id and
//! episode seed ever written depends on these bits.
//!
//! Why by hand: the `fnv` crate has the 64-bit hash only, behind `std::hash::Hasher`, where
//! hashing a `str` appends a 0xff byte; the two loops here are the reference's definition.

const OFFSET_32: u32 = 0x811c_9dc5;
const PRIME_32: u32 = 0x0100_0193;
const OFFSET_64: u64 = 0xcbf2_9ce4_8422_2325;
const PRIME_64: u64 = 0x0000_0100_0000_01b3;

/// FNV-1a, 32 bits: each byte xored in, then a multiply by the FNV prime.
pub fn fnv1a_32(bytes: &[u8]) -> u32 {
    bytes
        .iter()
        .fold(OFFSET_32, |h, &b| (h ^ u32::from(b)).wrapping_mul(PRIME_32))
}

/// FNV-1a, 64 bits.
pub fn fnv1a_64(bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(OFFSET_64, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME_64))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference's test vectors (Noll's FNV test suite): the empty string is the offset
    /// basis, then "a" and "foobar".
    #[test]
    fn fnv1a_gives_the_reference_test_vectors_at_both_widths() {
        assert_eq!(fnv1a_32(b""), 0x811c_9dc5);
        assert_eq!(fnv1a_32(b"a"), 0xe40c_292c);
        assert_eq!(fnv1a_32(b"foobar"), 0xbf9c_f968);
        assert_eq!(fnv1a_64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a_64(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(fnv1a_64(b"foobar"), 0x8594_4171_f739_67e8);
    }
}
