//! Seeded random streams. Every random quantity of a simulation is drawn from its own ChaCha8
//! stream whose seed is derived from the master seed, a stream tag and indices (frame, row), so
//! the numbers drawn never depend on the order in which rayon schedules the work: the output
//! is byte-identical whatever the number of threads.

use rand::rngs::ChaCha8Rng;
use rand::SeedableRng;

/// Tags of the independent random streams of a simulation.
#[derive(Debug, Clone, Copy)]
#[repr(u64)]
pub(crate) enum Stream {
    /// Tilt innovations (AR(1)) or the frozen-flow screen.
    Tilt = 1,
    /// The field that modulates the blur width across the frame.
    BlurVariation = 2,
    /// Sensor noise.
    Noise = 3,
    /// The procedural background.
    Texture = 4,
    /// The camera's random walk.
    Camera = 5,
    /// Object paths and looks.
    Objects = 6,
    /// The dust plumes' blobs (one stream per object and emission frame).
    Plume = 7,
    /// The jitter of a camera that follows an object.
    Follow = 8,
    /// Where an object that replaces one that left enters the view (long sequences; item =
    /// its id).
    Spawn = 9,
    /// The random-field tiles of an unbounded background (long sequences; item = the tile).
    TextureTiles = 10,
    /// The shapes of an unbounded background, per cell (long sequences; item = the cell).
    TextureShapes = 11,
    /// The tiles of an unbounded frozen-flow tilt screen (long sequences; item = the tile).
    TiltTiles = 12,
}

/// SplitMix64's finaliser (Steele, Lea and Flood, "Fast splittable pseudorandom number
/// generators", OOPSLA 2014): a bijective mix of 64 bits.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of stream `stream`, item `a`, sub-item `b` (frame and row, say) under `master`.
pub(crate) fn derive(master: u64, stream: Stream, a: u64, b: u64) -> u64 {
    mix(mix(mix(master ^ mix(stream as u64)) ^ a) ^ mix(b.wrapping_add(0x5851_F42D_4C95_7F2D)))
}

/// A generator for a derived seed.
pub(crate) fn rng(master: u64, stream: Stream, a: u64, b: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(derive(master, stream, a, b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_seeds_differ_by_stream_and_index() {
        let s = [
            derive(1, Stream::Tilt, 0, 0),
            derive(1, Stream::Tilt, 1, 0),
            derive(1, Stream::Tilt, 0, 1),
            derive(1, Stream::Noise, 0, 0),
            derive(2, Stream::Tilt, 0, 0),
        ];
        for i in 0..s.len() {
            for j in i + 1..s.len() {
                assert_ne!(s[i], s[j], "{i} {j}");
            }
        }
        assert_eq!(derive(7, Stream::Camera, 3, 4), derive(7, Stream::Camera, 3, 4));
    }
}
