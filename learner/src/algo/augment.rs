//! Image augmentation for updates: DrQ's random shift (Kostrikov et al. 2020; not in the
//! paper). Each sampled sequence moves by one random offset of up to `pad` pixels in each
//! direction, edges replicated, so its frames stay consistent for the memory's unroll.
//! Acting, evaluation and saliency see the frames as rendered.

use rand::Rng;

use crate::algo::replay::{Replay, Sampled};

/// A batch as the learner trains on it: `sequences` x `steps` samples with `prefix`
/// context frames drawn from `replay`, each sequence then shifted by up to `pad` pixels.
pub fn sample_shifted(
    replay: &Replay,
    rng: &mut impl Rng,
    [sequences, steps, prefix]: [usize; 3],
    image: Option<[usize; 3]>,
    pad: usize,
) -> Sampled {
    let mut batch = replay.sample(rng, sequences, steps, prefix);
    if let Some(image) = image {
        random_shift(
            &mut batch.images,
            batch.sequences,
            batch.length,
            image,
            pad,
            rng,
        );
    }
    batch
}

/// Shifts `sequences` runs of `frames` images (each `[h, w, c]` uint8, row-major) in place.
pub fn random_shift(
    images: &mut [u8],
    sequences: usize,
    frames: usize,
    [h, w, c]: [usize; 3],
    pad: usize,
    rng: &mut impl Rng,
) {
    let frame_bytes = h * w * c;
    assert_eq!(
        images.len(),
        sequences * frames * frame_bytes,
        "image batch size"
    );
    if pad == 0 {
        return;
    }
    let pad = pad as i64;
    let row_bytes = w * c;
    let mut source = vec![0u8; frame_bytes];
    for sequence in images.chunks_exact_mut(frames * frame_bytes) {
        let (dy, dx) = (rng.random_range(-pad..=pad), rng.random_range(-pad..=pad));
        if dy == 0 && dx == 0 {
            continue;
        }
        // Row by row: the columns that stay inside the frame move as one copy, the rest
        // repeat the edge pixel (a per-pixel loop cost ~1 ms per update at 416 frames).
        let shift = dx.unsigned_abs() as usize;
        let inside = w.saturating_sub(shift);
        for frame in sequence.chunks_exact_mut(frame_bytes) {
            source.copy_from_slice(frame);
            for y in 0..h {
                let from_row = (y as i64 + dy).clamp(0, h as i64 - 1) as usize * row_bytes;
                let from = &source[from_row..from_row + row_bytes];
                let to = &mut frame[y * row_bytes..(y + 1) * row_bytes];
                let (copied, edge) = if dx >= 0 {
                    to[..inside * c].copy_from_slice(&from[shift.min(w) * c..]);
                    (inside * c..row_bytes, &from[(w - 1) * c..])
                } else {
                    to[(w - inside) * c..].copy_from_slice(&from[..inside * c]);
                    (0..(w - inside) * c, &from[..c])
                };
                for pixel in to[copied].chunks_exact_mut(c) {
                    pixel.copy_from_slice(edge);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixel by pixel, as the shift is defined: output (y, x) shows source
    /// (clamp(y + dy), clamp(x + dx)).
    fn shifted_by_hand(frame: &[u8], [h, w, c]: [usize; 3], dy: i64, dx: i64) -> Vec<u8> {
        let clamp = |v: i64, size: usize| v.clamp(0, size as i64 - 1) as usize;
        let mut out = vec![0; frame.len()];
        for y in 0..h {
            for x in 0..w {
                let from = (clamp(y as i64 + dy, h) * w + clamp(x as i64 + dx, w)) * c;
                out[(y * w + x) * c..][..c].copy_from_slice(&frame[from..from + c]);
            }
        }
        out
    }

    #[test]
    fn the_row_copies_match_the_per_pixel_definition() {
        let (h, w, c) = (7, 6, 3);
        let frame: Vec<u8> = (0..h * w * c).map(|i| (i * 7 % 251) as u8).collect();
        let mut rng = crate::rng::stream(3, crate::rng::Purpose::Learner, 0);
        let mut seen = std::collections::HashSet::new();
        for _ in 0..200 {
            let mut shifted = frame.clone();
            // Replay the draw to know the offset it used.
            let mut replayed = rng.clone();
            random_shift(&mut shifted, 1, 1, [h, w, c], 2, &mut rng);
            let (dy, dx) = (
                replayed.random_range(-2i64..=2),
                replayed.random_range(-2i64..=2),
            );
            seen.insert((dy, dx));
            assert_eq!(
                shifted,
                shifted_by_hand(&frame, [h, w, c], dy, dx),
                "({dy}, {dx})"
            );
        }
        assert_eq!(seen.len(), 25, "every offset of a 2-pixel pad was drawn");
    }

    #[test]
    fn a_sequence_moves_as_one_within_the_pad() {
        let (h, w, c) = (6, 5, 2);
        // Pixel value encodes (y, x): a shift shows as a constant offset away from edges.
        let frame: Vec<u8> = (0..h * w * c).map(|i| ((i / c) as u8) * 2).collect();
        let mut images = [frame.clone(), frame.clone(), frame.clone(), frame.clone()].concat();
        let mut rng = crate::rng::stream(7, crate::rng::Purpose::Learner, 0);
        let mut moved = 0;
        for _ in 0..20 {
            let mut batch = images.clone();
            random_shift(&mut batch, 2, 2, [h, w, c], 1, &mut rng);
            for sequence in batch.chunks_exact(2 * h * w * c) {
                let (a, b) = sequence.split_at(h * w * c);
                assert_eq!(a, b, "frames of one sequence move together");
                // The centre pixel (2, 2) now shows a neighbour within 1 pixel.
                let centre = a[(2 * w + 2) * c] as i64 / 2;
                let (y, x) = (centre / w as i64, centre % w as i64);
                assert!((y - 2).abs() <= 1 && (x - 2).abs() <= 1, "{y},{x}");
                moved += usize::from(a != frame.as_slice());
            }
        }
        assert!(moved > 20, "most draws move the frame ({moved} of 40)");
        // pad 0 leaves the batch alone.
        let before = images.clone();
        random_shift(&mut images, 2, 2, [h, w, c], 0, &mut rng);
        assert_eq!(images, before);
    }
}
