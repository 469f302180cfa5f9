//! Pictures of explained episodes: heat-map overlays (warm = focus), upscaled so that a
//! person can see a 32 x 32 frame, with the memory models' contextual attention drawn as
//! bars under each frame (oldest step left, newest right).
//!
//! An episode's maps share one colour scale, its minimum to its 99.5th percentile over every
//! step (an episode whose maps are all one constant draws as bare frames), so within a row
//! of a strip, and across a GIF, a paler frame is one where the model cared less about any
//! pixel than at its peaks; rows (models, whose maps are of different kinds) are scaled
//! apart. A pixel is the frame blended with the heat colour, the more the higher the map
//! there.
//! Each bar's height is its weight over the largest weight of that window; a uniform
//! window (every weight 1/W) draws as equal bars.

use std::path::Path;

use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Frame, Rgb, RgbImage, RgbaImage};

use super::font;
use super::Explained;
use crate::error::Result;

/// Screen pixels between cells, and the height of the context-attention bars.
const GAP: u32 = 4;
const BARS: u32 = 40;
/// Screen pixels per font pixel of the labels.
const LABEL_SCALE: u32 = 3;
const BACKGROUND: Rgb<u8> = Rgb([255, 255, 255]);
/// The blend at a map's maximum: 0 shows the frame alone, 1 the heat colour alone.
const MAX_BLEND: f32 = 0.65;

/// A colour for v in [0, 1]: dark blue, blue, cyan, yellow, red (warm = high).
pub fn heat_colour(v: f32) -> [u8; 3] {
    const STOPS: [(f32, [f32; 3]); 5] = [
        (0.0, [0.0, 0.0, 0.5]),
        (0.25, [0.0, 0.3, 1.0]),
        (0.5, [0.0, 0.9, 0.9]),
        (0.75, [1.0, 0.9, 0.0]),
        (1.0, [0.9, 0.0, 0.0]),
    ];
    let v = if v.is_finite() {
        v.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let i = STOPS
        .iter()
        .rposition(|(at, _)| *at <= v)
        .unwrap_or(0)
        .min(3);
    let ((a, ca), (b, cb)) = (STOPS[i], STOPS[i + 1]);
    let t = (v - a) / (b - a);
    std::array::from_fn(|k| ((ca[k] + t * (cb[k] - ca[k])) * 255.0).round() as u8)
}

/// The colour scale of maps: their finite minimum and maximum.
pub fn map_range<'a>(maps: impl IntoIterator<Item = &'a [f32]>) -> (f32, f32) {
    maps.into_iter()
        .flatten()
        .filter(|v| v.is_finite())
        .fold((f32::MAX, f32::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)))
}

/// The colour scale, in words, for the maps' JSON.
pub const NORMALISATION: &str = "one colour scale per row (run): from the minimum of the \
    episode's drawn maps (bare frame) to their 99.5th percentile (full heat)";

/// Where an episode's scale tops out: this quantile of all its map values, so that a few
/// spikes (perturbation saliency has them) do not leave every other frame bare; values
/// above draw at full heat.
const SCALE_QUANTILE: f64 = 0.995;

/// An episode's colour scale: from the minimum over every step's drawn map to its
/// `SCALE_QUANTILE` quantile (the maximum where that quantile is the minimum).
fn episode_range(episode: &Explained) -> (f32, f32) {
    robust_range(
        episode
            .steps
            .iter()
            .flat_map(|s| s.drawn.iter().copied())
            .collect(),
    )
}

/// The finite minimum of `values` and their `SCALE_QUANTILE` quantile (or maximum).
fn robust_range(mut values: Vec<f32>) -> (f32, f32) {
    values.retain(|v| v.is_finite());
    let (min, max) = map_range([values.as_slice()]);
    if values.is_empty() {
        return (min, max);
    }
    let at = ((values.len() - 1) as f64 * SCALE_QUANTILE).round() as usize;
    let (_, top, _) = values.select_nth_unstable_by(at, f32::total_cmp);
    if *top > min {
        (min, *top)
    } else {
        (min, max)
    }
}

/// The frame (H x W x 3 bytes) with `map` (H x W) over it, each pixel `scale` x `scale`,
/// coloured on the scale `(min, max)`.
pub fn overlay(
    frame: &[u8],
    map: &[f32],
    h: u32,
    w: u32,
    scale: u32,
    (min, max): (f32, f32),
) -> RgbImage {
    RgbImage::from_fn(w * scale, h * scale, |x, y| {
        let (r, c) = ((y / scale) as usize, (x / scale) as usize);
        let i = r * w as usize + c;
        let v = if max > min {
            (map[i] - min) / (max - min)
        } else {
            0.0
        };
        let heat = heat_colour(v);
        let blend = MAX_BLEND * v.clamp(0.0, 1.0);
        Rgb(std::array::from_fn(|k| {
            let pixel = frame[3 * i + k] as f32;
            ((1.0 - blend) * pixel + blend * heat[k] as f32).round() as u8
        }))
    })
}

/// Bars of the window's attention weights, `width` x `BARS` pixels.
pub fn context_bars(weights: &[f32], width: u32) -> RgbImage {
    let mut bars = RgbImage::from_pixel(width, BARS, Rgb([235, 235, 235]));
    let max = weights.iter().cloned().fold(0.0f32, f32::max);
    if max <= 0.0 || weights.is_empty() {
        return bars;
    }
    let each = width as f32 / weights.len() as f32;
    for (j, &weight) in weights.iter().enumerate() {
        let v = weight / max;
        let height = (v * (BARS - 2) as f32).round() as u32;
        let colour = Rgb(heat_colour(v));
        let (from, to) = ((j as f32 * each) as u32 + 1, ((j + 1) as f32 * each) as u32);
        for x in from..to.max(from + 1).min(width) {
            for y in BARS - height..BARS {
                bars.put_pixel(x, y, colour);
            }
        }
    }
    bars
}

/// One cell: a step's overlay on the colour scale `range`, with its attention bars under it
/// when it has them.
fn cell(episode: &Explained, step: usize, scale: u32, range: (f32, f32)) -> RgbImage {
    let record = &episode.steps[step];
    let [h, w] = episode.frame_hw;
    let picture = overlay(&record.frame, &record.drawn, h, w, scale, range);
    let Some(weights) = &record.context else {
        return picture;
    };
    let mut out = RgbImage::from_pixel(picture.width(), picture.height() + BARS, BACKGROUND);
    image::imageops::replace(&mut out, &picture, 0, 0);
    image::imageops::replace(
        &mut out,
        &context_bars(weights, picture.width()),
        0,
        picture.height() as i64,
    );
    out
}

/// Cells laid out in rows and columns with gaps, each row led by its label and each
/// column headed by its own (either list may be empty).
fn grid(rows: Vec<Vec<RgbImage>>, row_labels: &[String], column_labels: &[String]) -> RgbImage {
    let label = |t: &String| font::text(t, LABEL_SCALE);
    let left = row_labels
        .iter()
        .map(|t| label(t).width() + GAP)
        .max()
        .unwrap_or(0);
    let top = if column_labels.is_empty() {
        0
    } else {
        7 * LABEL_SCALE + GAP
    };
    let widths: Vec<u32> = (0..rows.iter().map(Vec::len).max().unwrap_or(0))
        .map(|j| {
            rows.iter()
                .filter_map(|r| r.get(j))
                .map(|c| c.width())
                .max()
                .unwrap_or(0)
        })
        .collect();
    let heights: Vec<u32> = rows
        .iter()
        .map(|r| r.iter().map(|c| c.height()).max().unwrap_or(0))
        .collect();
    let width = left + widths.iter().map(|w| w + GAP).sum::<u32>();
    let height = top + heights.iter().map(|h| h + GAP).sum::<u32>();
    let mut out = RgbImage::from_pixel(width.max(1), height.max(1), BACKGROUND);
    let mut x = left;
    for (j, w) in widths.iter().enumerate() {
        if let Some(text) = column_labels.get(j) {
            image::imageops::replace(&mut out, &label(text), x as i64, 0);
        }
        x += w + GAP;
    }
    let mut y = top;
    for (i, (row, h)) in rows.iter().zip(&heights).enumerate() {
        if let Some(text) = row_labels.get(i) {
            let text = label(text);
            let middle = y + h.saturating_sub(text.height()) / 2;
            image::imageops::replace(&mut out, &text, 0, middle as i64);
        }
        let mut x = left;
        for (c, w) in row.iter().zip(&widths) {
            image::imageops::replace(&mut out, c, x as i64, y as i64);
            x += w + GAP;
        }
        y += h + GAP;
    }
    out
}

/// The strip: one row per explained episode, led by its model's name, one column per
/// shown step, headed by its number (fig. 4's layout).
pub fn strip(episodes: &[Explained], steps: &[usize], scale: u32) -> RgbImage {
    grid(
        episodes
            .iter()
            .map(|e| {
                let range = episode_range(e);
                steps.iter().map(|&s| cell(e, s, scale, range)).collect()
            })
            .collect(),
        &episodes.iter().map(|e| e.model.clone()).collect::<Vec<_>>(),
        &steps.iter().map(|s| format!("t={s}")).collect::<Vec<_>>(),
    )
}

/// The whole episode as an animated GIF, the runs side by side (each headed by its
/// model's name, the step's number on the left), 10 frames a second.
pub fn episode_gif(episodes: &[Explained], scale: u32, path: &Path) -> Result<()> {
    let length = episodes.iter().map(|e| e.steps.len()).min().unwrap_or(0);
    let file = std::fs::File::create(path)?;
    let mut encoder = GifEncoder::new_with_speed(std::io::BufWriter::new(file), 10);
    encoder.set_repeat(Repeat::Infinite)?;
    let names: Vec<String> = episodes.iter().map(|e| e.model.clone()).collect();
    let ranges: Vec<(f32, f32)> = episodes.iter().map(episode_range).collect();
    for step in 0..length {
        let picture = grid(
            vec![episodes
                .iter()
                .zip(&ranges)
                .map(|(e, &range)| cell(e, step, scale, range))
                .collect()],
            &[format!("t={step:02}")],
            &names,
        );
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(picture).into_rgba8();
        let frame = Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(100, 1));
        encoder.encode_frame(frame)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_warmest_pixel_is_where_the_map_peaks() {
        let frame = vec![128u8; 4 * 4 * 3];
        let mut map = vec![0.0f32; 16];
        map[6] = 2.0; // row 1, column 2
        map[5] = 1.0;
        let picture = overlay(&frame, &map, 4, 4, 3, map_range([map.as_slice()]));
        assert_eq!(picture.dimensions(), (12, 12));
        let red =
            |x: u32, y: u32| picture.get_pixel(x, y)[0] as i32 - picture.get_pixel(x, y)[2] as i32;
        // The peak (normalised to 1) draws red over the grey frame; zeros leave it grey.
        assert!(red(2 * 3 + 1, 3 + 1) > 100, "{:?}", picture.get_pixel(7, 4));
        assert_eq!(picture.get_pixel(0, 0), &Rgb([128, 128, 128]));
        assert!(red(3 + 1, 3 + 1) < red(2 * 3 + 1, 3 + 1));
        // A constant map draws the bare frame.
        let bare = overlay(
            &frame,
            &[0.3; 16],
            4,
            4,
            1,
            map_range([[0.3f32; 16].as_slice()]),
        );
        assert!(bare.pixels().all(|p| p == &Rgb([128, 128, 128])));
        // On a shared scale, a map of half the episode's peak draws paler than the peak:
        // a frame is not its own hot spot.
        let half: Vec<f32> = map.iter().map(|v| v / 2.0).collect();
        let range = map_range([map.as_slice(), half.as_slice()]);
        assert_eq!(range, (0.0, 2.0));
        let paler = overlay(&frame, &half, 4, 4, 3, range);
        let peak = overlay(&frame, &map, 4, 4, 3, range);
        let warm = |p: &RgbImage| p.get_pixel(7, 4)[0] as i32 - p.get_pixel(7, 4)[2] as i32;
        assert!(warm(&paler) < warm(&peak), "{:?}", paler.get_pixel(7, 4));
        // Warm is high: red at the top, dark blue at the bottom.
        let [r, g, b] = heat_colour(1.0);
        assert!(r > 200 && g == 0 && b == 0, "{:?}", [r, g, b]);
        let [r, g, b] = heat_colour(0.0);
        assert!(r == 0 && g == 0 && b > 100, "{:?}", [r, g, b]);
    }

    #[test]
    fn a_few_spikes_do_not_set_the_scale_and_a_sparse_map_keeps_its_peak() {
        // 1000 values over [0, 1), one spike at 100: the scale tops out near 1.
        let mut values: Vec<f32> = (0..1000).map(|i| i as f32 / 1000.0).collect();
        values.push(100.0);
        let (min, top) = robust_range(values);
        assert_eq!(min, 0.0);
        assert!((0.99..1.0).contains(&top), "{top}");
        // Nearly all zeros: the quantile is the minimum, so the maximum scales instead.
        let mut sparse = vec![0.0f32; 1000];
        sparse[3] = 5.0;
        sparse.push(f32::NAN);
        assert_eq!(robust_range(sparse), (0.0, 5.0));
    }

    #[test]
    fn bars_grow_with_their_weight() {
        let bars = context_bars(&[0.1, 0.0, 0.4, 0.5], 40);
        let filled = |x: u32| {
            (0..BARS)
                .filter(|&y| bars.get_pixel(x, y) != &Rgb([235, 235, 235]))
                .count()
        };
        assert_eq!(filled(5), ((0.2 * (BARS - 2) as f32).round()) as usize);
        assert_eq!(filled(15), 0);
        assert!(filled(25) < filled(35));
        assert_eq!(filled(35), (BARS - 2) as usize);
    }
}
