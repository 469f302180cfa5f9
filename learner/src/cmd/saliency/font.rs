//! A 5 x 7 pixel font for the few labels the pictures carry (model names and step
//! numbers): no font file to ship or find.

use image::{Rgb, RgbImage};

/// Rows of a glyph, top first; `#` is ink.
fn glyph(c: char) -> Option<[&'static str; 7]> {
    Some(match c {
        'a' => [
            ".....", ".....", ".###.", "....#", ".####", "#...#", ".####",
        ],
        'c' => [
            ".....", ".....", ".###.", "#....", "#....", "#....", ".###.",
        ],
        'g' => [
            ".....", ".####", "#...#", "#...#", ".####", "....#", ".###.",
        ],
        'i' => [
            "..#..", ".....", ".##..", "..#..", "..#..", "..#..", ".###.",
        ],
        'm' => [
            ".....", ".....", "##.#.", "#.#.#", "#.#.#", "#.#.#", "#.#.#",
        ],
        'n' => [
            ".....", ".....", "#.##.", "##..#", "#...#", "#...#", "#...#",
        ],
        'o' => [
            ".....", ".....", ".###.", "#...#", "#...#", "#...#", ".###.",
        ],
        's' => [
            ".....", ".....", ".####", "#....", ".###.", "....#", "####.",
        ],
        't' => [
            ".#...", ".#...", "####.", ".#...", ".#...", ".#..#", "..##.",
        ],
        'v' => [
            ".....", ".....", "#...#", "#...#", "#...#", ".#.#.", "..#..",
        ],
        '=' => [
            ".....", ".....", "#####", ".....", "#####", ".....", ".....",
        ],
        '0' => [
            ".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###.",
        ],
        '1' => [
            "..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###.",
        ],
        '2' => [
            ".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####",
        ],
        '3' => [
            "####.", "....#", "....#", ".###.", "....#", "....#", "####.",
        ],
        '4' => [
            "...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#.",
        ],
        '5' => [
            "#####", "#....", "####.", "....#", "....#", "#...#", ".###.",
        ],
        '6' => [
            ".###.", "#....", "#....", "####.", "#...#", "#...#", ".###.",
        ],
        '7' => [
            "#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#...",
        ],
        '8' => [
            ".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###.",
        ],
        '9' => [
            ".###.", "#...#", "#...#", ".####", "....#", "....#", ".###.",
        ],
        ' ' => ["....."; 7],
        _ => return None,
    })
}

/// `text` in dark ink on white, each font pixel `scale` x `scale`; a character the font
/// lacks draws as a hollow box.
pub fn text(text: &str, scale: u32) -> RgbImage {
    let advance = 6 * scale;
    let width = (text.chars().count() as u32 * advance).max(1);
    let mut out = RgbImage::from_pixel(width, 7 * scale, Rgb([255, 255, 255]));
    for (i, c) in text.chars().enumerate() {
        let rows = glyph(c.to_ascii_lowercase()).unwrap_or([
            "#####", "#...#", "#...#", "#...#", "#...#", "#...#", "#####",
        ]);
        for (y, row) in rows.iter().enumerate() {
            for (x, ink) in row.chars().enumerate() {
                if ink != '#' {
                    continue;
                }
                for dy in 0..scale {
                    for dx in 0..scale {
                        let px = i as u32 * advance + x as u32 * scale + dx;
                        out.put_pixel(px, y as u32 * scale + dy, Rgb([30, 30, 30]));
                    }
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_inked_where_their_glyphs_are() {
        let label = text("t=1", 2);
        assert_eq!(label.dimensions(), (3 * 12, 14));
        let ink = |img: &RgbImage| img.pixels().filter(|p| p[0] < 128).count();
        // "1" has 10 inked font pixels, each 2 x 2.
        assert_eq!(ink(&text("1", 2)), 10 * 4);
        assert!(ink(&label) > ink(&text("1", 2)));
        assert_eq!(ink(&text(" ", 2)), 0);
        // Every model name is drawn from real glyphs, not boxes.
        for name in ["sac", "vision", "cognition", "vacm"] {
            assert!(name.chars().all(|c| glyph(c).is_some()), "{name}");
        }
    }
}
