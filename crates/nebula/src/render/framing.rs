//! Framing: a camera that shows the whole lit nebula, filling most of the picture. The view
//! keeps its direction, up and field of view; the target moves to the centre of the light and the
//! eye backs off until the bright region fits.

use glam::Vec3;
use rayon::prelude::*;

use crate::bake::Bands;
use crate::grid::{Density, Emission, Volume};
use crate::params::{Camera, Framing};
use crate::render::light::{Light, LightRef};

/// The smallest radius framed, in cube units: a star that lights only a dot is shown in its
/// surroundings, not magnified.
pub const MIN_RADIUS: f32 = 0.35;
/// The share of the light the frame holds: the faint outskirts beyond may be cut. High, because
/// the asinh stretch shows gas far fainter than the peak.
pub const SHARE: f32 = 0.98;
/// The bright region's angular radius, as a fraction of the half field of view on the image's
/// narrower side.
pub const FILL: f32 = 0.9;

/// [`Framing::Fill`]'s crop: the frame's short side spans this share of the light's extent,
/// so that the nebula runs past the frame's edges as it does in photographs of H II regions,
/// which are cropped from larger fields.
pub const CROP: f32 = 0.55;

/// Where the light is: its luminance-weighted centre and the radius around it that holds
/// [`SHARE`] of the light; `None` for a volume without light.
pub fn light_extent(emission: &Emission) -> Option<(Vec3, f32)> {
    let volume = &emission.0;
    extent_of(volume, |v: [f32; 4]| [v[0], v[1], v[2]], |i| volume.voxels()[i])
}

/// [`light_extent`] of the light `bands` give `density` at `depths` (each voxel's smallest scaled
/// depth, in storage order): the same as of the emission volume they bake, without baking it.
pub fn fronts_extent(density: &Density, depths: &[f32], bands: &Bands) -> Option<(Vec3, f32)> {
    let volume = &density.0;
    if depths.len() != volume.voxels().len() {
        return None;
    }
    extent_of(volume, |(rho, x): ([f32; 4], f32)| bands.light(rho, x), |i| (volume.voxels()[i], depths[i]))
}

/// Volumes from this side on are framed from every other voxel along each axis: an eighth of
/// the work, for a centre and a radius that differ by a small part of a voxel.
pub const SPARSE_FROM: usize = 128;

/// The extent of the light `light` gives each voxel's `value` (by storage index) in a volume
/// of `volume`'s size; `None` also where the luminances (4 bytes a voxel) cannot be had, which
/// leaves the camera as it is.
fn extent_of<T>(
    volume: &Volume,
    light: impl Fn(T) -> [f32; 3] + Sync,
    value: impl Fn(usize) -> T + Sync,
) -> Option<(Vec3, f32)> {
    let n = volume.size();
    let stride = if n >= SPARSE_FROM { 2 } else { 1 };
    // The voxels looked at: (x, y, z) = stride (a, b, c), m to a side.
    let m = n.div_ceil(stride);
    let voxel = |k: usize| (k % m * stride, k / m % m * stride, k / (m * m) * stride);
    // The light is weighed where it is sampled, so the sparser grid takes the same centre.
    let position = |(x, y, z): (usize, usize, usize)| volume.centre(x, y, z);
    // Worked out once, for the two passes below (the light of fronts costs three bands a voxel).
    let mut luminances = Vec::new();
    if luminances.try_reserve_exact(m * m * m).is_err() {
        return None;
    }
    (0..m * m * m)
        .into_par_iter()
        .map(|k| {
            let (x, y, z) = voxel(k);
            let v = light(value(x + n * (y + n * z)));
            0.2126 * v[0] + 0.7152 * v[1] + 0.0722 * v[2]
        })
        .collect_into_vec(&mut luminances);
    // Per slice, in order: the weighted sum of positions, the weight, and the peak.
    let slices: Vec<([f64; 4], f32)> = (0..m)
        .into_par_iter()
        .map(|c| {
            let mut sum = [0.0f64; 4];
            let mut peak = 0.0f32;
            let first = c * m * m;
            for (k, &l) in luminances[first..first + m * m].iter().enumerate().map(|(k, l)| (first + k, l)) {
                if l > 0.0 {
                    let p = position(voxel(k));
                    let w = f64::from(l);
                    sum = [
                        sum[0] + w * f64::from(p.x),
                        sum[1] + w * f64::from(p.y),
                        sum[2] + w * f64::from(p.z),
                        sum[3] + w,
                    ];
                    peak = peak.max(l);
                }
            }
            (sum, peak)
        })
        .collect();
    let (sum, peak) = slices.iter().fold(([0.0f64; 4], 0.0f32), |(s, p), (t, q)| {
        ([s[0] + t[0], s[1] + t[1], s[2] + t[2], s[3] + t[3]], p.max(*q))
    });
    if !(sum[3] > 0.0 && peak.is_finite()) {
        return None;
    }
    let centre = Vec3::new((sum[0] / sum[3]) as f32, (sum[1] / sum[3]) as f32, (sum[2] / sum[3]) as f32);
    // The radius within which SHARE of the light lies, from a histogram of distances weighted by
    // luminance (per slice, combined in order).
    const BINS: usize = 512;
    let reach = 2.0 * 3f32.sqrt();
    let histogram = (0..m)
        .into_par_iter()
        .map(|c| {
            let mut h = vec![0.0f64; BINS];
            let first = c * m * m;
            for (k, &l) in luminances[first..first + m * m].iter().enumerate().map(|(k, l)| (first + k, l)) {
                if l > 0.0 {
                    let d = (position(voxel(k)) - centre).length();
                    h[((d / reach * BINS as f32) as usize).min(BINS - 1)] += f64::from(l);
                }
            }
            h
        })
        .collect::<Vec<_>>()
        .into_iter()
        .fold(vec![0.0f64; BINS], |mut a, h| {
            a.iter_mut().zip(h).for_each(|(x, y)| *x += y);
            a
        });
    let mut cumulative = 0.0;
    let bin = histogram
        .iter()
        .position(|&w| {
            cumulative += w;
            cumulative >= f64::from(SHARE) * sum[3]
        })
        .unwrap_or(BINS - 1);
    let radius = (bin + 1) as f32 / BINS as f32 * reach;
    Some((centre, radius))
}

/// `camera` moved to frame `light` in an image of width/height `aspect`; the camera itself
/// where there is no light. Baked light and the render-time fronts that bake it give the same
/// camera. Deterministic whatever the thread count: the sums are taken slice by slice and
/// combined in order, and the maximum is exact.
pub fn frame(light: LightRef, camera: &Camera, aspect: f32, framing: Framing) -> Camera {
    let extent = match light {
        Light::Baked(emission) => light_extent(emission),
        Light::Fronts { density, depths, bands } => fronts_extent(density, depths, &bands),
    };
    let crop = match framing {
        Framing::Whole => 1.0,
        Framing::Fill => CROP,
    };
    frame_extent(extent.map(|(centre, radius)| (centre, radius * crop)), camera, aspect)
}

fn frame_extent(extent: Option<(Vec3, f32)>, camera: &Camera, aspect: f32) -> Camera {
    let Some((centre, radius)) = extent else {
        return camera.clone();
    };
    let back = (camera.eye - camera.target).normalize_or(Vec3::Z);
    let half_vertical = (camera.fov_y_degrees.to_radians() * 0.5).min(1.5);
    let half_horizontal = (half_vertical.tan() * aspect.clamp(1e-3, 1e3)).atan();
    let half = half_vertical.min(half_horizontal) * FILL;
    let distance = radius.max(MIN_RADIUS) / half.sin().max(1e-3);
    Camera { eye: centre + back * distance, target: centre, ..camera.clone() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::Volume;

    fn ball(centre: Vec3, radius: f32) -> Emission {
        let n = 32;
        let mut v = Volume::try_zeroed(n).unwrap();
        for i in 0..n * n * n {
            let p = v.centre(i % n, i / n % n, i / (n * n));
            if (p - centre).length() < radius {
                v.voxels_mut()[i] = [0.5, 0.5, 0.5, 0.0];
            }
        }
        Emission(v)
    }

    #[test]
    fn a_ball_of_light_is_centred_and_fills_the_frame() {
        let centre = Vec3::new(0.3, -0.2, 0.1);
        let emission = ball(centre, 0.4);
        let (found, radius) = light_extent(&emission).unwrap();
        assert!((found - centre).length() < 0.03, "{found}");
        // Nine tenths of a uniform ball's light lies within 0.9^(1/3) of its radius.
        assert!((radius - 0.4 * 0.9f32.cbrt()).abs() < 0.04, "{radius}");
        let camera = frame(Light::Baked(&emission), &Camera::default(), 4.0 / 3.0, Framing::Whole);
        assert_eq!(camera.target, found);
        // Same direction of view, and the ball's angular radius is FILL of the half field of view.
        let before = (Camera::default().eye - Camera::default().target).normalize();
        assert!(((camera.eye - camera.target).normalize() - before).length() < 1e-5);
        let angular = (radius / (camera.eye - camera.target).length()).asin();
        let half = (camera.fov_y_degrees.to_radians() * 0.5) * FILL;
        assert!((angular - half).abs() < 1e-4, "{angular} vs {half}");
        camera.validate().unwrap();
    }

    #[test]
    fn the_fill_framing_crops_the_same_centre_closer() {
        let emission = ball(Vec3::ZERO, 0.8);
        let whole = frame(Light::Baked(&emission), &Camera::default(), 4.0 / 3.0, Framing::Whole);
        let fill = frame(Light::Baked(&emission), &Camera::default(), 4.0 / 3.0, Framing::Fill);
        assert_eq!(whole.target, fill.target);
        let distance = |c: &Camera| (c.eye - c.target).length();
        assert!((distance(&fill) / distance(&whole) - CROP).abs() < 1e-4);
    }

    #[test]
    fn a_speck_of_light_is_not_magnified() {
        let speck = frame(Light::Baked(&ball(Vec3::ZERO, 0.1)), &Camera::default(), 1.0, Framing::Whole);
        let ball = frame(
            Light::Baked(&ball(Vec3::ZERO, MIN_RADIUS / 0.9f32.cbrt())),
            &Camera::default(),
            1.0,
            Framing::Whole,
        );
        let distance = |c: &Camera| (c.eye - c.target).length();
        assert!((distance(&speck) - distance(&ball)).abs() < 0.1 * distance(&ball));
    }

    #[test]
    fn a_narrow_image_frames_by_its_width_and_darkness_changes_nothing() {
        let emission = ball(Vec3::ZERO, 0.5);
        let wide = frame(Light::Baked(&emission), &Camera::default(), 2.0, Framing::Whole);
        let narrow = frame(Light::Baked(&emission), &Camera::default(), 0.5, Framing::Whole);
        assert!((narrow.eye - narrow.target).length() > (wide.eye - wide.target).length());
        let dark = Emission(Volume::try_zeroed(16).unwrap());
        assert_eq!(frame(Light::Baked(&dark), &Camera::default(), 1.0, Framing::Whole), Camera::default());
    }

    #[test]
    fn deterministic_whatever_the_thread_count() {
        let gas = crate::generate(
            &crate::GasParams { size: 24, seed: 3, ..crate::GasParams::default() },
            &crate::Silent,
        )
        .unwrap();
        let emission = crate::bake(&gas, &crate::EmissionParams::default(), &crate::Silent).unwrap();
        crate::sys::same_on_one_thread_and_three(|| {
            frame(Light::Baked(&emission), &Camera::default(), 1.5, Framing::Whole)
        });
    }

    #[test]
    fn fronts_frame_as_the_emission_they_bake() {
        let gas = crate::GasParams { size: 24, ..crate::Preset::Default.gas() };
        let density = crate::generate(&gas, &crate::Silent).unwrap();
        let params = crate::Preset::Default.emission_params().with_star(Vec3::new(0.2, 0.1, 0.0));
        let (emission, depths) = crate::bake::bake_keeping_depths(&density, &params, &crate::Silent).unwrap();
        let bands = Bands::of(&params);
        assert_eq!(fronts_extent(&density, &depths, &bands), light_extent(&emission));
        assert!(light_extent(&emission).is_some());
        let camera = Camera::default();
        let fronts = Light::Fronts { density: &density, depths: &depths[..], bands };
        assert_eq!(
            frame(fronts, &camera, 1.5, Framing::Whole),
            frame(Light::Baked(&emission), &camera, 1.5, Framing::Whole)
        );
        // Depths that do not fit the density frame nothing.
        assert_eq!(fronts_extent(&density, &depths[1..], &bands), None);
    }
}
