//! TBR frames as the network takes them: each stored byte (a pixel's bins as bits, see
//! [`super::tbr`]) becomes the float32 `(byte - mean) / std`, the normalisation learned on the
//! training split (docs/design.md, Features). Training reads frames as bytes and converts one
//! batch at a time with this, so only the batch the model sees is ever float32; the
//! normalisation itself is learned from the bytes' histogram ([`grey_histogram`]).

use crate::error::{Error, Result};

/// Write `(frames[i] as f32 - mean) / std` to `out[i]`, in float32 as numpy computes it.
///
/// Through a table of the 256 values, so the result is bit-exact with
/// `(frames.astype(float32) - float32(mean)) / float32(std)`. `out` must be as long as
/// `frames`; `mean` must be finite and `std` finite and positive.
pub fn normalise_frames(frames: &[u8], mean: f32, std: f32, out: &mut [f32]) -> Result<()> {
    if !mean.is_finite() || !std.is_finite() || std <= 0.0 {
        return Err(Error::InvalidConfig {
            name: "normalisation",
            reason: format!("mean must be finite and std finite and > 0, got {mean} and {std}"),
        });
    }
    if out.len() != frames.len() {
        return Err(Error::InvalidConfig {
            name: "out",
            reason: format!("holds {} values for {} frame bytes", out.len(), frames.len()),
        });
    }
    let mut table = [0f32; 256];
    for (v, slot) in table.iter_mut().enumerate() {
        *slot = (v as f32 - mean) / std;
    }
    for (o, &b) in out.iter_mut().zip(frames) {
        *o = table[b as usize];
    }
    Ok(())
}

/// Count each byte value of `frames`: `out[v]` is how many bytes equal `v`.
pub fn grey_histogram(frames: &[u8]) -> [u64; 256] {
    // four tables, so runs of one value (most pixels are 0) do not wait on one counter
    let mut part = [[0u64; 256]; 4];
    let mut quads = frames.chunks_exact(4);
    for q in &mut quads {
        part[0][q[0] as usize] += 1;
        part[1][q[1] as usize] += 1;
        part[2][q[2] as usize] += 1;
        part[3][q[3] as usize] += 1;
    }
    for &b in quads.remainder() {
        part[0][b as usize] += 1;
    }
    let mut out = [0u64; 256];
    for (v, slot) in out.iter_mut().enumerate() {
        *slot = part.iter().map(|p| p[v]).sum();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_histogram_counts_every_byte() {
        let frames: Vec<u8> = (0..1003u32).map(|i| (i * 7 % 256) as u8).collect();
        let h = grey_histogram(&frames);
        for (v, &count) in h.iter().enumerate() {
            assert_eq!(count, frames.iter().filter(|&&b| b as usize == v).count() as u64);
        }
        assert_eq!(grey_histogram(&[]), [0; 256]);
    }

    #[test]
    fn every_byte_is_its_normalised_value() {
        let frames: Vec<u8> = (0..=255).collect();
        let mut out = vec![0f32; 256];
        normalise_frames(&frames, 3.5, 7.25, &mut out).unwrap();
        for (b, o) in frames.iter().zip(&out) {
            assert_eq!(o.to_bits(), ((*b as f32 - 3.5) / 7.25).to_bits());
        }
    }

    #[test]
    fn bad_normalisation_or_length_is_an_error() {
        let mut out = vec![0f32; 2];
        assert!(normalise_frames(&[1, 2], 0.0, 0.0, &mut out).is_err());
        assert!(normalise_frames(&[1, 2], f32::NAN, 1.0, &mut out).is_err());
        assert!(normalise_frames(&[1, 2, 3], 0.0, 1.0, &mut out).is_err());
        assert!(normalise_frames(&[], 0.0, 1.0, &mut []).is_ok());
    }
}
