//! Error metrics between a GPU frame and the ground truth: FLIP (mean and
//! 99th percentile, through the `nv-flip` crate, on sRGB 8-bit images as
//! they are displayed), RMSE in linear colour, intersection over union of two
//! masks, and the tessellated sphere's measured geometric error.

use glam::{DVec3, Vec3};

use crate::core::color::linear_to_srgb;
use crate::core::components::Sphere;
use crate::core::mesh::sphere_mesh;
use crate::error::SceneError;

/// FLIP's mean and 99th percentile over a frame, and its per-pixel error map.
#[derive(Debug, Clone)]
pub struct Flip {
    /// Mean error in [0, 1].
    pub mean: f64,
    /// 99th percentile.
    pub p99: f64,
    /// The error map, magma-coloured, for failure images.
    pub map: image::RgbImage,
}

/// Linear RGB to sRGB 8-bit (clamped), as an sRGB render target stores it.
pub fn encode_srgb8(c: DVec3) -> [u8; 3] {
    let e = |v: f64| (linear_to_srgb(v as f32) * 255.0 + 0.5) as u8;
    [e(c.x), e(c.y), e(c.z)]
}

/// An RGB image of linear colours encoded to sRGB.
pub fn srgb_image(width: u32, height: u32, linear: &[DVec3]) -> image::RgbImage {
    let mut img = image::RgbImage::new(width, height);
    for (p, c) in img.pixels_mut().zip(linear) {
        *p = image::Rgb(encode_srgb8(*c));
    }
    img
}

/// FLIP between two sRGB images of the same size, at the default viewing
/// conditions (67 pixels per degree: a 0.7 m distance from a 24″ 4K-wide monitor).
pub fn flip(reference: &image::RgbImage, test: &image::RgbImage) -> Flip {
    assert_eq!(
        reference.dimensions(),
        test.dimensions(),
        "FLIP of images of different sizes"
    );
    let (w, h) = reference.dimensions();
    let r = nv_flip::FlipImageRgb8::with_data(w, h, reference.as_raw());
    let t = nv_flip::FlipImageRgb8::with_data(w, h, test.as_raw());
    let error = nv_flip::flip(r, t, nv_flip::DEFAULT_PIXELS_PER_DEGREE);
    let mut pool = nv_flip::FlipPool::from_image(&error);
    let map = error.apply_color_lut(&nv_flip::magma_lut());
    Flip {
        mean: f64::from(pool.mean()),
        p99: f64::from(pool.get_percentile(0.99, true)),
        map: image::RgbImage::from_raw(w, h, map.to_vec()).unwrap_or_else(|| image::RgbImage::new(w, h)),
    }
}

/// Root-mean-square difference of linear RGB over all channels.
pub fn rmse(reference: &[DVec3], test: &[[f32; 4]]) -> f64 {
    let n = reference.len().min(test.len()).max(1);
    let sum: f64 = reference
        .iter()
        .zip(test)
        .map(|(r, t)| (*r - DVec3::new(f64::from(t[0]), f64::from(t[1]), f64::from(t[2]))).length_squared())
        .sum();
    (sum / (3 * n) as f64).sqrt()
}

/// |A ∩ B| / |A ∪ B| (1 when both are empty).
pub fn iou(a: &[bool], b: &[bool]) -> f64 {
    let (mut inter, mut union) = (0usize, 0usize);
    for (x, y) in a.iter().zip(b) {
        inter += usize::from(*x && *y);
        union += usize::from(*x || *y);
    }
    if union == 0 { 1.0 } else { inter as f64 / union as f64 }
}

/// IoU of two coverage maps (each pixel's covered fraction, 0 to 1) as
/// areas: Σ min(a, b) / Σ max(a, b); 1 where both are empty. For masks of 0
/// and 1 it is [`iou`]. Thresholding anti-aliased masks at one half instead
/// would count a pixel two of whose four samples hit as wholly inside: that
/// biases every 4-sample mask outward, and favours a mesh, whose inscribed
/// polygon is a little smaller than the sphere, over the sphere itself.
pub fn area_iou(a: &[f64], b: &[f64]) -> f64 {
    let (mut inter, mut union) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        inter += x.min(*y);
        union += x.max(*y);
    }
    if union == 0.0 { 1.0 } else { inter / union }
}

/// The mesh's largest distance inside the true sphere, measured: every
/// triangle sampled on a barycentric grid, the worst `r − |p|`.
pub fn mesh_radial_error(sphere: &Sphere) -> Result<f64, SceneError> {
    let mesh = sphere_mesh(sphere)?;
    let r = f64::from(sphere.radius);
    let steps = 8;
    let mut worst: f64 = 0.0;
    for tri in mesh.indices.chunks(3) {
        let [a, b, c] = [0, 1, 2].map(|k| Vec3::from(mesh.positions[tri[k] as usize]).as_dvec3());
        for i in 0..=steps {
            for j in 0..=(steps - i) {
                let (u, v) = (f64::from(i) / f64::from(steps), f64::from(j) / f64::from(steps));
                let p = a + (b - a) * u + (c - a) * v;
                worst = worst.max(r - p.length());
            }
        }
    }
    Ok(worst)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::mesh::sphere_error_bound;

    #[test]
    fn iou_and_rmse_of_known_inputs() {
        assert_eq!(iou(&[true, true, false, false], &[true, false, true, false]), 1.0 / 3.0);
        assert_eq!(iou(&[false; 4], &[false; 4]), 1.0);
        // Areas: hard masks agree with `iou`; a half-covered pixel counts half.
        assert_eq!(area_iou(&[1.0, 1.0, 0.0, 0.0], &[1.0, 0.0, 1.0, 0.0]), 1.0 / 3.0);
        assert_eq!(area_iou(&[1.0, 0.5], &[1.0, 0.25]), 1.25 / 1.5);
        assert_eq!(area_iou(&[0.0; 3], &[0.0; 3]), 1.0);
        let r = [DVec3::ZERO, DVec3::ONE];
        let t = [[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 0.0, 1.0]];
        assert!((rmse(&r, &t) - (1.0f64 / 6.0).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn flip_is_zero_for_equal_images_and_grows_with_the_difference() {
        let a = image::RgbImage::from_pixel(64, 64, image::Rgb([100, 120, 140]));
        assert!(flip(&a, &a).mean < 1e-6);
        let mut b = a.clone();
        for x in 16..48 {
            for y in 16..48 {
                b.put_pixel(x, y, image::Rgb([200, 60, 40]));
            }
        }
        let mut c = a.clone();
        for x in 16..48 {
            for y in 16..48 {
                c.put_pixel(x, y, image::Rgb([110, 125, 140]));
            }
        }
        let (big, small) = (flip(&a, &b), flip(&a, &c));
        assert!(
            big.mean > small.mean && small.mean > 0.0,
            "{} vs {}",
            big.mean,
            small.mean
        );
        assert!(big.p99 >= big.mean);
    }

    #[test]
    fn measured_mesh_error_is_below_the_closed_form_and_falls_as_n_squared() {
        let mut last = f64::INFINITY;
        for n in [8, 16, 32, 64, 128] {
            let s = Sphere::new(1.0, n, n).expect("sphere");
            let measured = mesh_radial_error(&s).expect("mesh");
            let bound = sphere_error_bound(1.0, n);
            assert!(
                measured <= bound && measured > 0.25 * bound,
                "n = {n}: {measured} vs {bound}"
            );
            assert!(measured < last / 3.0, "n = {n}: {measured} after {last}");
            last = measured;
        }
    }
}
