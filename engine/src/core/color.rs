//! Colour encoding shared by everything that turns linear radiance into
//! pixels on the CPU: captures of float targets and the ground truth's images.

/// The sRGB transfer function (IEC 61966-2-1), clamped to [0, 1]; NaN encodes as 0.
pub fn linear_to_srgb(c: f32) -> f32 {
    let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
    if c <= 0.003_130_8 {
        c * 12.92
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_transfer_function_meets_its_published_points() {
        // IEC 61966-2-1: linear 0.0031308 is 0.04045 encoded; 0.5 encodes as 0.7354 (to 4 places).
        assert!((linear_to_srgb(0.003_130_8) - 0.040_45).abs() < 1e-5);
        assert!((linear_to_srgb(0.5) - 0.7354).abs() < 1e-4);
        assert_eq!(linear_to_srgb(0.0), 0.0);
        assert!((linear_to_srgb(2.0) - 1.0).abs() < 1e-6, "values above 1 encode as 1");
        assert_eq!(linear_to_srgb(f32::NAN), 0.0);
    }
}
