//! A simulated home for the simulated robot: boxes standing on a floor
//! inside four walls, ray-cast into the RGB-D frame a pinhole camera at a
//! pose in the map would see. What stands where is known exactly, so a
//! test can hold what perception measured (a passage's width, the robot's
//! position, distances) against the truth.

use image::{ImageBuffer, Luma, Rgb, RgbImage};
use mars_wire::{CameraPose, Pose2};

/// An axis-aligned box in the map, metres (`z` up from the floor).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// The low corner.
    pub min: [f64; 3],
    /// The high corner.
    pub max: [f64; 3],
}

/// A room (its inside is free) with boxes standing in it.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxWorld {
    /// The room's walls, floor (z = 0) and ceiling.
    pub room: Aabb,
    /// Solid boxes and their colours.
    pub boxes: Vec<(Aabb, [u8; 3])>,
}

/// A pinhole camera: its pose in the map and its matrix, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Where it stands and looks.
    pub pose: CameraPose,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Focal length, pixels (square pixels).
    pub focal_px: f64,
}

impl PinholeCamera {
    /// The 3x3 matrix, row by row, principal point at the centre.
    pub fn matrix(&self) -> [f64; 9] {
        let (cx, cy) = (
            f64::from(self.width_px) / 2.0,
            f64::from(self.height_px) / 2.0,
        );
        [
            self.focal_px,
            0.0,
            cx,
            0.0,
            self.focal_px,
            cy,
            0.0,
            0.0,
            1.0,
        ]
    }
}

/// One rendered frame: the colour image and depth along the optical axis
/// in millimetres (0 where the ray leaves the room: never inside it).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Colour, 8 bits a channel.
    pub rgb: RgbImage,
    /// Depth, millimetres.
    pub depth_mm: ImageBuffer<Luma<u16>, Vec<u16>>,
}

impl Frame {
    /// The colour image as PNG bytes.
    pub fn rgb_png(&self) -> Vec<u8> {
        png(&self.rgb)
    }

    /// The depth image as 16-bit greyscale PNG bytes (millimetres).
    pub fn depth_png(&self) -> Vec<u8> {
        png(&self.depth_mm)
    }
}

fn png<P: image::PixelWithColorType>(img: &ImageBuffer<P, Vec<P::Subpixel>>) -> Vec<u8>
where
    [P::Subpixel]: image::EncodableLayout,
{
    let mut out = std::io::Cursor::new(Vec::new());
    // Writing a PNG into memory fails only on allocation.
    img.write_to(&mut out, image::ImageFormat::Png)
        .expect("PNG encoding into memory");
    out.into_inner()
}

/// The free width between the doorway world's two cabinets, metres.
pub const DOORWAY_GAP_M: f64 = 0.8;
/// The centre of the doorway world's gap in the map, metres.
pub const DOORWAY_GAP_CENTRE_M: [f64; 2] = [3.25, 0.3];

impl BoxWorld {
    /// A 6 m by 5 m room crossed by two cabinets 1.2 m high, 2 m ahead of
    /// the camera of [`BoxWorld::doorway_camera`], that leave a gap of
    /// [`DOORWAY_GAP_M`] centred on [`DOORWAY_GAP_CENTRE_M`]: a doorway
    /// too narrow for a wheelchair.
    pub fn doorway() -> Self {
        let [gx, gy] = DOORWAY_GAP_CENTRE_M;
        let half = DOORWAY_GAP_M / 2.0;
        let cabinet = [110, 74, 48];
        BoxWorld {
            room: Aabb {
                min: [0.0, -2.5, 0.0],
                max: [6.0, 2.5, 2.5],
            },
            boxes: vec![
                (
                    Aabb {
                        min: [gx - 0.25, -2.5, 0.0],
                        max: [gx + 0.25, gy - half, 1.2],
                    },
                    cabinet,
                ),
                (
                    Aabb {
                        min: [gx - 0.25, gy + half, 0.0],
                        max: [gx + 0.25, 2.5, 1.2],
                    },
                    cabinet,
                ),
            ],
        }
    }

    /// The robot's camera in the doorway world: 1 m up at (1.0, 0.3),
    /// facing the map's `x`, tilted 25 degrees down, 320 x 240 pixels with a
    /// 300 px focal length (56 degrees across).
    pub fn doorway_camera() -> PinholeCamera {
        PinholeCamera {
            pose: CameraPose {
                x_m: 1.0,
                y_m: 0.3,
                z_m: 1.0,
                yaw_rad: 0.0,
                pitch_rad: 25f64.to_radians(),
            },
            width_px: 320,
            height_px: 240,
            focal_px: 300.0,
        }
    }

    /// Where the robot stands when its camera is [`BoxWorld::doorway_camera`]:
    /// the camera is mounted 0.2 m ahead of its centre.
    pub fn doorway_robot() -> Pose2 {
        Pose2 {
            x_m: 0.8,
            y_m: 0.3,
            yaw_rad: 0.0,
        }
    }

    /// What `camera` sees.
    pub fn render(&self, camera: &PinholeCamera) -> Frame {
        let p = camera.pose;
        let (sy, cy) = p.yaw_rad.sin_cos();
        let (sp, cp) = p.pitch_rad.sin_cos();
        // The optical frame in the map: forward tilted down by the pitch,
        // right clockwise of the heading, down = forward x right.
        let forward = [cy * cp, sy * cp, -sp];
        let right = [sy, -cy, 0.0];
        let down = cross(forward, right);
        let origin = [p.x_m, p.y_m, p.z_m];
        let (w, h) = (camera.width_px, camera.height_px);
        let (cx, cyp) = (f64::from(w) / 2.0, f64::from(h) / 2.0);
        let light = normalise([-0.4, 0.3, 0.85]);
        let mut rgb = RgbImage::new(w, h);
        let mut depth = ImageBuffer::new(w, h);
        for v in 0..h {
            for u in 0..w {
                let a = (f64::from(u) + 0.5 - cx) / camera.focal_px;
                let b = (f64::from(v) + 0.5 - cyp) / camera.focal_px;
                // Optical z = 1: the hit's t is its depth along the axis.
                let dir = [
                    forward[0] + a * right[0] + b * down[0],
                    forward[1] + a * right[1] + b * down[1],
                    forward[2] + a * right[2] + b * down[2],
                ];
                let Some((t, normal, colour)) = self.hit(origin, dir) else {
                    continue;
                };
                let at = [
                    origin[0] + t * dir[0],
                    origin[1] + t * dir[1],
                    origin[2] + t * dir[2],
                ];
                let shade = 0.55 + 0.45 * dot(normal, light).abs();
                let tile = if normal[2] > 0.5 {
                    // Floor tiles of 0.5 m, in two tones.
                    if ((at[0] / 0.5).floor() + (at[1] / 0.5).floor()) as i64 % 2 == 0 {
                        1.0
                    } else {
                        0.82
                    }
                } else {
                    1.0
                };
                let c = colour.map(|k| (f64::from(k) * shade * tile).clamp(0.0, 255.0) as u8);
                rgb.put_pixel(u, v, Rgb(c));
                depth.put_pixel(u, v, Luma([(t * 1000.0).round().min(65_535.0) as u16]));
            }
        }
        Frame {
            rgb,
            depth_mm: depth,
        }
    }

    /// The nearest surface along a ray: distance (in units of `dir`), its
    /// normal and colour.
    fn hit(&self, o: [f64; 3], dir: [f64; 3]) -> Option<(f64, [f64; 3], [u8; 3])> {
        let mut best: Option<(f64, [f64; 3], [u8; 3])> = None;
        // The room from inside: the far face along each axis.
        for axis in 0..3 {
            if dir[axis].abs() < 1e-12 {
                continue;
            }
            let (plane, sign) = if dir[axis] > 0.0 {
                (self.room.max[axis], -1.0)
            } else {
                (self.room.min[axis], 1.0)
            };
            let t = (plane - o[axis]) / dir[axis];
            if t > 1e-9 && best.is_none_or(|b| t < b.0) {
                let mut n = [0.0; 3];
                n[axis] = sign;
                let colour = match axis {
                    2 if sign > 0.0 => [196, 164, 120],
                    2 => [235, 235, 230],
                    _ => [214, 206, 188],
                };
                best = Some((t, n, colour));
            }
        }
        for (b, colour) in &self.boxes {
            if let Some((t, n)) = slab(b, o, dir)
                && best.is_none_or(|x| t < x.0)
            {
                best = Some((t, n, *colour));
            }
        }
        best
    }
}

/// Where a ray enters a box from outside, and the face's normal.
fn slab(b: &Aabb, o: [f64; 3], dir: [f64; 3]) -> Option<(f64, [f64; 3])> {
    let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
    let mut normal = [0.0; 3];
    for axis in 0..3 {
        if dir[axis].abs() < 1e-12 {
            if o[axis] < b.min[axis] || o[axis] > b.max[axis] {
                return None;
            }
            continue;
        }
        let (mut near, mut far) = (
            (b.min[axis] - o[axis]) / dir[axis],
            (b.max[axis] - o[axis]) / dir[axis],
        );
        if near > far {
            std::mem::swap(&mut near, &mut far);
        }
        if near > t0 {
            // Entered through the face the ray runs into.
            t0 = near;
            normal = [0.0; 3];
            normal[axis] = -dir[axis].signum();
        }
        t1 = t1.min(far);
    }
    (t0 <= t1 && t0 > 1e-9).then_some((t0, normal))
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalise(a: [f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_centre_ray_meets_the_floor_where_the_tilt_says() {
        let cam = BoxWorld::doorway_camera();
        let f = BoxWorld::doorway().render(&cam);
        // Straight ahead, 25 degrees down from 1 m: the floor at
        // 1 / sin(25 deg) = 2.37 m along the axis, 2.14 m ahead; the
        // cabinets start 2.0 m ahead, so the centre pixel sees the gap's
        // floor.
        let z = f64::from(f.depth_mm.get_pixel(160, 120).0[0]) / 1000.0;
        assert!((z - 1.0 / 25f64.to_radians().sin()).abs() < 0.02, "{z}");
        // A cabinet face to the left of the gap: nearer than the floor behind it.
        let side = f64::from(f.depth_mm.get_pixel(40, 100).0[0]) / 1000.0;
        assert!(side > 1.9 && side < 2.4, "{side}");
        assert!(
            f.depth_mm.pixels().all(|p| p.0[0] > 0),
            "a closed room: every ray hits"
        );
    }

    #[test]
    fn frames_encode_as_png() {
        let f = BoxWorld::doorway().render(&BoxWorld::doorway_camera());
        let depth = image::load_from_memory(&f.depth_png()).expect("depth png");
        assert!(matches!(depth, image::DynamicImage::ImageLuma16(_)));
        assert_eq!(depth.width(), 320);
        let rgb = image::load_from_memory(&f.rgb_png()).expect("rgb png");
        assert_eq!((rgb.width(), rgb.height()), (320, 240));
    }
}
