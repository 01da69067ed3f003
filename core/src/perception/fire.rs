//! A colour rule for flames, so a visible fire becomes a High hazard without
//! any model: the YCbCr rules of Celik and Demirel (2009), "Fire detection in
//! video sequences using a generic color model", plus two of our own that cut
//! the false positives we saw on skin and flat orange objects: blue well below
//! green, and a bright, nearly white core in each region.
//!
//! Known false positives: warm lamps and candles (they are small flames of
//! light), sunsets through windows, glowing orange objects with a specular
//! highlight. Known misses: smoke without flame, flames smaller than
//! [`MIN_AREA_FRACTION`] of the image, deep red embers without a bright core.

use crate::geometry::PixelBox;

/// |Cb - Cr| at least this (Celik and Demirel's tau).
pub const CHROMA_GAP: f32 = 40.0;
/// A region must cover at least this share of the image.
pub const MIN_AREA_FRACTION: f64 = 0.01;
/// At least this share of a region must be a bright core (Y > [`CORE_LUMA`]).
pub const MIN_CORE_FRACTION: f64 = 0.08;
/// Flame colour has blue below this share of green (skin and wood have more).
pub const BLUE_TO_GREEN: f32 = 0.4;
/// Luma of a flame's core.
pub const CORE_LUMA: f32 = 215.0;
/// The image is sampled so its longer side has at most this many pixels.
pub const MAX_SAMPLE_SIDE: u32 = 320;

/// A region of fire-coloured pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct FireRegion {
    /// Bounding box in the original image's pixels.
    pub box_px: PixelBox,
    /// Share of the image it covers.
    pub area_fraction: f64,
    /// Share of its pixels that are a bright core.
    pub core_fraction: f64,
    /// A heuristic score in [0, 0.95], rising with core and size.
    pub confidence: f64,
}

fn ycbcr(r: f32, g: f32, b: f32) -> (f32, f32, f32) {
    (
        0.299 * r + 0.587 * g + 0.114 * b,
        128.0 - 0.168_736 * r - 0.331_264 * g + 0.5 * b,
        128.0 + 0.5 * r - 0.418_688 * g - 0.081_312 * b,
    )
}

/// Finds fire-coloured regions in an RGB8 image (`rgb.len() == width * height * 3`).
/// Returns nothing for a malformed buffer.
pub fn detect_fire(rgb: &[u8], width: u32, height: u32) -> Vec<FireRegion> {
    let (w, h) = (width as usize, height as usize);
    if w == 0 || h == 0 || rgb.len() != w * h * 3 {
        return Vec::new();
    }
    let step = (width.max(height).div_ceil(MAX_SAMPLE_SIDE)).max(1) as usize;
    let (sw, sh) = (w.div_ceil(step), h.div_ceil(step));
    let mut pix = Vec::with_capacity(sw * sh);
    let (mut ys, mut cbs, mut crs) = (0f64, 0f64, 0f64);
    for y in (0..h).step_by(step) {
        for x in (0..w).step_by(step) {
            let i = (y * w + x) * 3;
            let (r, g, b) = (
                f32::from(rgb[i]),
                f32::from(rgb[i + 1]),
                f32::from(rgb[i + 2]),
            );
            let (l, cb, cr) = ycbcr(r, g, b);
            ys += f64::from(l);
            cbs += f64::from(cb);
            crs += f64::from(cr);
            pix.push((l, cb, cr, g, b));
        }
    }
    let n = pix.len() as f64;
    let (ym, cbm, crm) = ((ys / n) as f32, (cbs / n) as f32, (crs / n) as f32);
    let fire: Vec<bool> = pix
        .iter()
        .map(|&(l, cb, cr, g, b)| {
            l > cb
                && cr > cb
                && l > ym
                && cb < cbm
                && cr > crm
                && (cb - cr).abs() >= CHROMA_GAP
                && b < BLUE_TO_GREEN * g.max(1.0)
                || (l > CORE_LUMA && cr > cb && b < 0.85 * g.max(1.0))
        })
        .collect();
    // Eight-connected regions of fire pixels.
    let mut label = vec![u32::MAX; fire.len()];
    let mut regions = Vec::new();
    let mut stack = Vec::new();
    for start in 0..fire.len() {
        if !fire[start] || label[start] != u32::MAX {
            continue;
        }
        let id = regions.len() as u32;
        label[start] = id;
        stack.push(start);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0, 0);
        let (mut count, mut core) = (0usize, 0usize);
        while let Some(i) = stack.pop() {
            let (x, y) = (i % sw, i / sw);
            count += 1;
            if pix[i].0 > CORE_LUMA {
                core += 1;
            }
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x);
            y1 = y1.max(y);
            for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= sw as i64 || ny >= sh as i64 {
                        continue;
                    }
                    let j = ny as usize * sw + nx as usize;
                    if fire[j] && label[j] == u32::MAX {
                        label[j] = id;
                        stack.push(j);
                    }
                }
            }
        }
        regions.push((count, core, x0, y0, x1, y1));
    }
    regions
        .into_iter()
        .filter_map(|(count, core, x0, y0, x1, y1)| {
            let area_fraction = count as f64 / n;
            let core_fraction = core as f64 / count as f64;
            // A region that is all core is a lamp or a window, not a flame.
            if area_fraction < MIN_AREA_FRACTION
                || !(MIN_CORE_FRACTION..=0.9).contains(&core_fraction)
            {
                return None;
            }
            let colour_only = count - core;
            if (colour_only as f64) < 0.1 * count as f64 {
                return None;
            }
            let to = |v: usize, max: usize| ((v * step) as f64).min(max as f64);
            let box_px = PixelBox::new(to(x0, w), to(y0, h), to(x1 + 1, w), to(y1 + 1, h)).ok()?;
            let confidence = (0.4 + core_fraction + 4.0 * area_fraction).min(0.95);
            Some(FireRegion {
                box_px,
                area_fraction,
                core_fraction,
                confidence,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A grey room with, optionally, a painted patch.
    fn image(patch: impl Fn(f32, f32) -> Option<[u8; 3]>) -> (Vec<u8>, u32, u32) {
        let (w, h) = (320u32, 240u32);
        let mut v = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                let c = patch(x as f32, y as f32).unwrap_or([110, 112, 118]);
                v.extend(c);
            }
        }
        (v, w, h)
    }

    /// A flame: a white-yellow core inside orange, inside red.
    fn flame(x: f32, y: f32) -> Option<[u8; 3]> {
        let d = ((x - 160.0) / 30.0).hypot((y - 150.0) / 50.0);
        if d < 0.4 {
            Some([255, 245, 200])
        } else if d < 0.8 {
            Some([255, 170, 30])
        } else if d < 1.0 {
            Some([230, 80, 10])
        } else {
            None
        }
    }

    #[test]
    fn a_flame_is_found_where_it_is() {
        let (v, w, h) = image(flame);
        let found = detect_fire(&v, w, h);
        assert_eq!(found.len(), 1, "{found:?}");
        let [x0, y0, x1, y1]: [f64; 4] = found[0].box_px.into();
        assert!(
            x0 > 120.0 && x1 < 200.0 && y0 > 90.0 && y1 < 210.0,
            "{found:?}"
        );
        assert!(found[0].confidence > 0.5);
    }

    #[test]
    fn skin_flat_orange_and_a_plain_room_are_not_fire() {
        let skin =
            |x: f32, y: f32| ((x - 160.0).hypot(y - 120.0) < 60.0).then_some([224, 172, 140]);
        let orange =
            |x: f32, y: f32| ((x - 160.0).hypot(y - 120.0) < 40.0).then_some([240, 130, 20]);
        for (name, (v, w, h)) in [
            ("skin", image(skin)),
            ("orange", image(orange)),
            ("room", image(|_, _| None)),
        ] {
            assert!(detect_fire(&v, w, h).is_empty(), "{name}");
        }
        assert!(detect_fire(&[1, 2], 10, 10).is_empty(), "malformed buffer");
    }
}
