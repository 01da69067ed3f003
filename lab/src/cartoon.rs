//! The stylised level of the paper's evaluation: the same photos made to
//! look drawn, by a filter with a seed (the paper's cartoon set is not
//! available). Texture is smoothed away, each channel keeps a few flat
//! levels, and strong edges become ink lines; the seed picks the number of
//! levels, the ink's threshold and a tint, so one seed always gives the
//! same picture and a set can be drawn in several styles.

use crate::cli::CartoonArgs;
use anyhow::Context;
use image::{Rgb, RgbImage, imageops};
use std::io::Write;

/// How one seed draws: flat levels per channel, the gradient (0-255 units
/// of luminance per pixel, Sobel) above which a pixel is ink, and a tint
/// added to each channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Flat levels a channel keeps, 3 to 6.
    pub levels: u8,
    /// Sobel gradient of the luminance above which a pixel is drawn as ink.
    pub ink_above: f32,
    /// Added to red, green and blue before the levels, -24 to 24 each.
    pub tint: [i16; 3],
    /// Gaussian blur that smooths texture first, pixels (sigma).
    pub smooth_px: f32,
}

/// splitmix64: the next of a seeded sequence of 64-bit numbers.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl Style {
    /// The style of `seed`.
    pub fn of(seed: u64) -> Style {
        let mut s = seed;
        let mut pick = |n: u64| next(&mut s) % n;
        let levels = 3 + pick(4) as u8;
        let ink_above = 90.0 + pick(61) as f32;
        let tint = [0; 3].map(|_: i16| pick(49) as i16 - 24);
        let smooth_px = 1.0 + pick(11) as f32 / 10.0;
        Style {
            levels,
            ink_above,
            tint,
            smooth_px,
        }
    }
}

/// `v` (0-255) moved to the middle of its flat level of `levels`.
fn flatten(v: i16, levels: u8) -> u8 {
    let v = v.clamp(0, 255) as f32;
    let step = 256.0 / f32::from(levels);
    let band = (v / step).floor().min(f32::from(levels) - 1.0);
    ((band + 0.5) * step).round().clamp(0.0, 255.0) as u8
}

fn luma(p: &Rgb<u8>) -> f32 {
    0.299 * f32::from(p[0]) + 0.587 * f32::from(p[1]) + 0.114 * f32::from(p[2])
}

/// `photo` drawn in the style of `seed`, the same size.
pub fn cartoon(photo: &RgbImage, seed: u64) -> RgbImage {
    let style = Style::of(seed);
    let smooth = imageops::blur(photo, style.smooth_px);
    let (w, h) = smooth.dimensions();
    let lum: Vec<f32> = smooth.pixels().map(luma).collect();
    let at = |x: i64, y: i64| -> f32 {
        let x = x.clamp(0, i64::from(w) - 1) as usize;
        let y = y.clamp(0, i64::from(h) - 1) as usize;
        lum[y * w as usize + x]
    };
    RgbImage::from_fn(w, h, |x, y| {
        let (x, y) = (i64::from(x), i64::from(y));
        let gx = (at(x + 1, y - 1) + 2.0 * at(x + 1, y) + at(x + 1, y + 1))
            - (at(x - 1, y - 1) + 2.0 * at(x - 1, y) + at(x - 1, y + 1));
        let gy = (at(x - 1, y + 1) + 2.0 * at(x, y + 1) + at(x + 1, y + 1))
            - (at(x - 1, y - 1) + 2.0 * at(x, y - 1) + at(x + 1, y - 1));
        if (gx * gx + gy * gy).sqrt() > style.ink_above {
            return Rgb([20, 20, 20]);
        }
        let p = smooth.get_pixel(x as u32, y as u32);
        Rgb([0, 1, 2].map(|c| flatten(i16::from(p[c]) + style.tint[c], style.levels)))
    })
}

/// `mars-lab cartoon`: draws the photo in the style of the seed into a new
/// PNG file, and says the style.
pub fn run(a: &CartoonArgs, out: &mut impl Write) -> anyhow::Result<()> {
    let photo = image::ImageReader::open(&a.photo)
        .with_context(|| format!("opening {}", a.photo.display()))?
        .with_guessed_format()
        .with_context(|| format!("reading {}", a.photo.display()))?
        .decode()
        .with_context(|| format!("decoding {}", a.photo.display()))?
        .to_rgb8();
    let drawn = cartoon(&photo, a.seed);
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&a.out)
        .with_context(|| format!("creating {} (it is never written over)", a.out.display()))?;
    drawn
        .write_to(&mut std::io::BufWriter::new(file), image::ImageFormat::Png)
        .with_context(|| format!("writing {}", a.out.display()))?;
    writeln!(
        out,
        "{}: seed {} ({:?})",
        a.out.display(),
        a.seed,
        Style::of(a.seed)
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// A photo-like test picture: smooth gradients with grain, and a dark
    /// square with a hard edge.
    fn picture() -> RgbImage {
        let mut grain = 7u64;
        RgbImage::from_fn(120, 80, |x, y| {
            let n = (next(&mut grain) % 17) as u8;
            if (40..80).contains(&x) && (20..60).contains(&y) {
                Rgb([30 + n, 25 + n, 20 + n])
            } else {
                Rgb([
                    (x * 2) as u8 + n,
                    (y * 3) as u8 + n,
                    180u8.saturating_sub(n),
                ])
            }
        })
    }

    #[test]
    fn one_seed_draws_the_same_picture_and_another_seed_another() {
        let p = picture();
        let a = cartoon(&p, 11);
        assert_eq!(a.dimensions(), p.dimensions());
        assert_eq!(a, cartoon(&p, 11));
        assert!(
            (12..40).any(|s| Style::of(s) != Style::of(11) && cartoon(&p, s) != a),
            "other seeds draw otherwise"
        );
    }

    #[test]
    fn styles_stay_in_their_ranges() {
        for seed in 0..500 {
            let s = Style::of(seed);
            assert!((3..=6).contains(&s.levels), "{s:?}");
            assert!((90.0..=150.0).contains(&s.ink_above), "{s:?}");
            assert!(s.tint.iter().all(|t| (-24..=24).contains(t)), "{s:?}");
            assert!((1.0..=2.0).contains(&s.smooth_px), "{s:?}");
        }
    }

    #[test]
    fn colours_become_a_few_flat_levels_and_hard_edges_ink() {
        let p = picture();
        for seed in [1, 2, 3] {
            let style = Style::of(seed);
            let drawn = cartoon(&p, seed);
            let colours: HashSet<[u8; 3]> = drawn.pixels().map(|q| q.0).collect();
            let before: HashSet<[u8; 3]> = p.pixels().map(|q| q.0).collect();
            let most = usize::from(style.levels).pow(3) + 1;
            assert!(colours.len() <= most, "{seed}: {} colours", colours.len());
            assert!(
                before.len() > 10 * colours.len(),
                "{seed}: {} before",
                before.len()
            );
            // The square's left edge is ink; its middle and the far
            // background are not.
            let ink = |x, y| drawn.get_pixel(x, y).0 == [20, 20, 20];
            assert!(
                (25..55).filter(|&y| ink(40, y) || ink(39, y)).count() > 20,
                "{seed}: {style:?}"
            );
            assert!(!ink(60, 40) && !ink(5, 70), "{seed}");
        }
    }

    #[test]
    fn a_flat_level_is_the_middle_of_its_band() {
        // Four levels: bands of 64, middles 32, 96, 160, 224.
        assert_eq!(
            [0, 63, 64, 200, 255, -9, 300].map(|v| flatten(v, 4)),
            [32, 32, 96, 224, 224, 32, 224]
        );
    }
}
