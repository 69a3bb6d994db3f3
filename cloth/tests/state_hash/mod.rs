//! A fingerprint of a simulation state, for tests that hold a run bit for bit to another.

use clothfit_cloth::dynamics::ClothState;

/// FNV-1a over the bits of every position and velocity.
pub fn fingerprint(state: &ClothState) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    for v in state.positions.iter().chain(&state.velocities) {
        for c in v.iter() {
            for byte in c.to_bits().to_le_bytes() {
                hash ^= u64::from(byte);
                hash = hash.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    hash
}
