//! numpy's `SeedSequence` state words (`numpy.random.SeedSequence(entropy).generate_state(n)`,
//! 32-bit words, no spawn key), the hashing of O'Neill's `seed_seq` improvement that numpy
//! documents in `numpy/random/bit_generator.pyx`.
//!
//! gazeintent derives one reproducible sampling seed per (seed, track, recomputation) this way;
//! computing it here instead of through numpy's Python-level object costs nanoseconds instead
//! of microseconds per box, with the same words.

const INIT_A: u32 = 0x43b0_d7e5;
const MULT_A: u32 = 0x931e_8875;
const INIT_B: u32 = 0x8b51_f9dd;
const MULT_B: u32 = 0x58f3_8ded;
const MIX_MULT_L: u32 = 0xca01_f9dd;
const MIX_MULT_R: u32 = 0x4973_f715;
const XSHIFT: u32 = 16;
const POOL_SIZE: usize = 4;

/// The 32-bit words numpy makes of a sequence of non-negative integers: each integer as its
/// little-endian 32-bit words (0 as one word 0), concatenated.
pub fn entropy_words(values: &[u128]) -> Vec<u32> {
    let mut out = Vec::with_capacity(values.len());
    for &v in values {
        if v == 0 {
            out.push(0);
        }
        let mut v = v;
        while v != 0 {
            out.push(v as u32);
            v >>= 32;
        }
    }
    out
}

/// The first `n_words` state words of a SeedSequence whose entropy is `entropy` (see
/// [`entropy_words`]).
pub fn seed_sequence_state(entropy: &[u32], n_words: usize) -> Vec<u32> {
    let mut hash_const = INIT_A;
    let mut hashmix = |v: u32| {
        let mut v = v ^ hash_const;
        hash_const = hash_const.wrapping_mul(MULT_A);
        v = v.wrapping_mul(hash_const);
        v ^ (v >> XSHIFT)
    };
    let mix = |x: u32, y: u32| {
        let r = MIX_MULT_L
            .wrapping_mul(x)
            .wrapping_sub(MIX_MULT_R.wrapping_mul(y));
        r ^ (r >> XSHIFT)
    };
    let mut pool = [0u32; POOL_SIZE];
    for (i, p) in pool.iter_mut().enumerate() {
        *p = hashmix(entropy.get(i).copied().unwrap_or(0));
    }
    for src in 0..POOL_SIZE {
        for dst in 0..POOL_SIZE {
            if src != dst {
                let h = hashmix(pool[src]);
                pool[dst] = mix(pool[dst], h);
            }
        }
    }
    for &e in entropy.iter().skip(POOL_SIZE) {
        for p in pool.iter_mut() {
            let h = hashmix(e);
            *p = mix(*p, h);
        }
    }
    let mut hash_const = INIT_B;
    (0..n_words)
        .map(|i| {
            let mut v = pool[i % POOL_SIZE] ^ hash_const;
            hash_const = hash_const.wrapping_mul(MULT_B);
            v = v.wrapping_mul(hash_const);
            v ^ (v >> XSHIFT)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn words_of_integers() {
        assert_eq!(
            entropy_words(&[0, 1, 1 << 32, (5u128 << 64) | 7]),
            vec![0, 1, 0, 1, 7, 0, 5]
        );
    }

    #[test]
    fn numpy_reference_values() {
        // numpy: SeedSequence(e).generate_state(n) for these e.
        assert_eq!(
            seed_sequence_state(&entropy_words(&[0, 3, 7]), 1),
            vec![NUMPY_0_3_7]
        );
        assert_eq!(
            seed_sequence_state(&entropy_words(&[12345]), 3),
            NUMPY_12345.to_vec()
        );
        assert_eq!(
            seed_sequence_state(&entropy_words(&[1, 2, 3, 4, 5, 6, 0xFFFF_FFFF_FFFF]), 5),
            NUMPY_LONG.to_vec()
        );
    }

    // From numpy 2.4.6 (see numpy_reference_values).
    const NUMPY_0_3_7: u32 = 2829527381;
    const NUMPY_12345: [u32; 3] = [2688385916, 3048105090, 4196366895];
    const NUMPY_LONG: [u32; 5] = [4111079874, 1637879591, 2846321307, 4088435756, 1135955853];

    proptest! {
        #[test]
        fn state_words_cycle_the_pool(e in proptest::collection::vec(any::<u32>(), 0..10)) {
            // Word i + 4 reuses pool word i with a different constant: differs almost surely,
            // and the first words do not depend on how many are asked for.
            let long = seed_sequence_state(&e, 8);
            prop_assert_eq!(&seed_sequence_state(&e, 3)[..], &long[..3]);
            // Trailing zero words beyond the pool are entropy too (numpy: [1, 0, 0, 0, 0] ≠ [1]).
            let mut padded = e.clone();
            padded.resize(e.len().max(POOL_SIZE) + 1, 0);
            prop_assert_ne!(seed_sequence_state(&padded, 4), seed_sequence_state(&e, 4));
        }
    }
}
