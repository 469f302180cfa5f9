//! Image augmentation for updates: DrQ's random shift (Kostrikov et al. 2020; not in the
//! paper). Each sampled sequence moves by one random offset of up to `pad` pixels in each
//! direction, edges replicated, so its frames stay consistent for the memory's unroll.
//! Acting, evaluation and saliency see the frames as rendered.

use rand::Rng;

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
    let clamp = |v: i64, size: usize| v.clamp(0, size as i64 - 1) as usize;
    let mut source = vec![0u8; frame_bytes];
    for sequence in images.chunks_exact_mut(frames * frame_bytes) {
        let (dy, dx) = (rng.random_range(-pad..=pad), rng.random_range(-pad..=pad));
        if dy == 0 && dx == 0 {
            continue;
        }
        for frame in sequence.chunks_exact_mut(frame_bytes) {
            source.copy_from_slice(frame);
            for y in 0..h {
                let from_row = clamp(y as i64 + dy, h) * w;
                for x in 0..w {
                    let from = (from_row + clamp(x as i64 + dx, w)) * c;
                    let to = (y * w + x) * c;
                    frame[to..to + c].copy_from_slice(&source[from..from + c]);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
