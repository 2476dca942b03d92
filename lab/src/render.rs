//! A small software rasteriser for looking at scenes: perspective camera,
//! z-buffer, Lambert shading. Enough to check assets and hanging poses by eye
//! without a viewer; `--obj` exports the same scene for a real one.

use image::{Rgb, RgbImage};
use lhgd_engine::geometry::{Real, Vec3};
use lhgd_engine::scene::mesh::TriMesh;

/// A mesh to draw, already in world coordinates, with its colour.
pub struct Drawable<'a> {
    pub mesh: &'a TriMesh,
    pub colour: [u8; 3],
}

/// Camera looking at the scene's bounding-box centre from `view_dir`.
pub struct Camera {
    pub view_dir: Vec3,
    /// Vertical field of view (degrees).
    pub fov_deg: Real,
}

impl Default for Camera {
    fn default() -> Self {
        Camera {
            view_dir: Vec3::new(0.9, -1.6, 0.8).normalize(),
            fov_deg: 30.0,
        }
    }
}

const BACKGROUND: [u8; 3] = [246, 246, 242];

/// Render the drawables into a `width × height` image.
pub fn render(items: &[Drawable<'_>], camera: &Camera, width: u32, height: u32) -> RgbImage {
    let mut img = RgbImage::from_pixel(width, height, Rgb(BACKGROUND));
    let (lo, hi) = items.iter().fold(
        (Vec3::splat(Real::INFINITY), Vec3::splat(Real::NEG_INFINITY)),
        |(lo, hi), d| {
            let (a, b) = d.mesh.bounds();
            (lo.min(a), hi.max(b))
        },
    );
    if !lo.is_finite() {
        return img;
    }
    let centre = (lo + hi) * 0.5;
    let radius = (hi - lo).length() * 0.5;
    let half_fov = (camera.fov_deg.to_radians() * 0.5).tan();
    let aspect = width as Real / height as Real;
    let dist = radius / half_fov.min(half_fov * aspect) * 1.05;
    let forward = -camera.view_dir.normalize();
    let eye = centre - forward * dist;
    let right = forward.cross(Vec3::Z).normalize();
    let up = right.cross(forward);
    let light = (camera.view_dir + Vec3::new(-0.3, 0.2, 0.9)).normalize();
    let mut depth = vec![Real::INFINITY; (width * height) as usize];
    let project = |p: Vec3| -> (Real, Real, Real) {
        let d = p - eye;
        let z = d.dot(forward);
        let x = d.dot(right) / (z * half_fov * aspect);
        let y = d.dot(up) / (z * half_fov);
        (
            (x * 0.5 + 0.5) * width as Real,
            (0.5 - y * 0.5) * height as Real,
            z,
        )
    };
    for item in items {
        let m = item.mesh;
        for t in &m.triangles {
            let [a, b, c] = t.map(|i| m.vertices[i as usize]);
            let n = (b - a).cross(c - a).normalize_or_zero();
            // Two-sided Lambert with an ambient floor.
            let shade = 0.35 + 0.65 * n.dot(light).abs();
            let colour = item.colour.map(|ch| (ch as Real * shade).min(255.0) as u8);
            let (p0, p1, p2) = (project(a), project(b), project(c));
            raster_triangle(&mut img, &mut depth, [p0, p1, p2], colour);
        }
    }
    img
}

fn raster_triangle(img: &mut RgbImage, depth: &mut [Real], p: [(Real, Real, Real); 3], colour: [u8; 3]) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    if p.iter().any(|q| q.2 <= 1e-4) {
        return; // behind the camera
    }
    let min_x = p
        .iter()
        .map(|q| q.0)
        .fold(Real::INFINITY, Real::min)
        .floor()
        .max(0.0) as i64;
    let max_x = (p.iter().map(|q| q.0).fold(Real::NEG_INFINITY, Real::max).ceil() as i64).min(w - 1);
    let min_y = p
        .iter()
        .map(|q| q.1)
        .fold(Real::INFINITY, Real::min)
        .floor()
        .max(0.0) as i64;
    let max_y = (p.iter().map(|q| q.1).fold(Real::NEG_INFINITY, Real::max).ceil() as i64).min(h - 1);
    let edge = |a: (Real, Real, Real), b: (Real, Real, Real), x: Real, y: Real| {
        (b.0 - a.0) * (y - a.1) - (b.1 - a.1) * (x - a.0)
    };
    let area = edge(p[0], p[1], p[2].0, p[2].1);
    if area.abs() < 1e-9 {
        return;
    }
    for y in min_y..=max_y {
        for x in min_x..=max_x {
            let (fx, fy) = (x as Real + 0.5, y as Real + 0.5);
            let w0 = edge(p[1], p[2], fx, fy) / area;
            let w1 = edge(p[2], p[0], fx, fy) / area;
            let w2 = 1.0 - w0 - w1;
            if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                continue;
            }
            let z = w0 * p[0].2 + w1 * p[1].2 + w2 * p[2].2;
            let idx = (y * w + x) as usize;
            if z < depth[idx] {
                depth[idx] = z;
                img.put_pixel(x as u32, y as u32, Rgb(colour));
            }
        }
    }
}

/// Tile equally sized panels into a grid with `cols` columns.
pub fn tile(panels: &[RgbImage], cols: usize) -> RgbImage {
    let (pw, ph) = panels.first().map_or((1, 1), |p| (p.width(), p.height()));
    let rows = panels.len().div_ceil(cols.max(1));
    let mut out = RgbImage::from_pixel(pw * cols as u32, ph * rows as u32, Rgb([255, 255, 255]));
    for (i, p) in panels.iter().enumerate() {
        let (cx, cy) = ((i % cols) as u32 * pw, (i / cols) as u32 * ph);
        image::imageops::overlay(&mut out, p, cx as i64, cy as i64);
    }
    out
}

/// Distinct colours for mugs.
pub const PALETTE: [[u8; 3]; 6] = [
    [214, 96, 77],
    [67, 147, 195],
    [102, 166, 30],
    [231, 171, 2],
    [117, 112, 179],
    [27, 158, 119],
];
/// Colour of racks.
pub const RACK_GREY: [u8; 3] = [150, 150, 155];

#[cfg(test)]
mod tests {
    use super::*;
    use lhgd_engine::scene::mesh::box_mesh;

    #[test]
    fn a_box_covers_the_middle_of_the_image_and_not_the_corners() {
        let m = box_mesh(Vec3::ZERO, Vec3::splat(0.1));
        let img = render(
            &[Drawable {
                mesh: &m,
                colour: [200, 0, 0],
            }],
            &Camera::default(),
            64,
            48,
        );
        assert_ne!(img.get_pixel(32, 24).0, BACKGROUND);
        assert_eq!(img.get_pixel(0, 0).0, BACKGROUND);
        assert!(img.get_pixel(32, 24).0[1] == 0, "box pixels carry the box colour");
    }
}
