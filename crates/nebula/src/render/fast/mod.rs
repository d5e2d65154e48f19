//! The fast ray caster: compact storage, empty-space skipping, early termination, SIMD trilinear
//! sampling, and rays in tiles over all cores. [`crate::render_reference`] is its reference;
//! [`cast`] is the entry point of both fast casters.
//!
//! - **Storage.** Emission is quantised to 16 bits per channel with a scale per channel (the
//!   scales fold into the blending factors), half the memory of `f32`.
//! - **Empty space.** A grid of 8^3-voxel blocks marks those whose samples are exactly zero (every
//!   voxel their trilinear footprint touches is zero). A ray jumps over such a block to its first
//!   sample beyond it; the samples skipped would have added exactly nothing, so the image is
//!   unchanged.
//! - **Early termination.** A ray stops once its transmittance is below 1/8192: what it could
//!   still add across the rest of the cube is then under 7e-4 of full brightness in any scene
//!   with emission under 1, a fifth of an 8-bit level at exposure 1.
//! - **Sampling.** The eight corners are fetched as four pairs of neighbours along x and blended z,
//!   y, x with 256-bit vector instructions (AVX2, also used at the AVX-512 level: a 512-bit first
//!   stage measured no faster); positions, cells and fractions are computed for a batch of eight
//!   samples in 256-bit lanes. The scalar version does the same operations in the same order, so
//!   every level gives the same image.
//! - **Tiles.** The vector levels march a tile's 64 rays together, each a batch of samples
//!   further in turn: the rays read the same part of the volume while it is in cache, and their
//!   independent work overlaps, where one ray's samples alone wait on each other's loads.

mod march;
mod slices;
mod storage;
#[cfg(target_arch = "x86_64")]
mod x86;

use rayon::prelude::*;

use crate::error::Result;
use crate::params::{Camera, Caster, RenderParams};
use crate::render::camera::RayGenerator;
use crate::render::detail::Modulation;
use crate::render::{Blend, Image, jitter_offset};
use crate::sys::progress::{Progress, Stage};
use crate::sys::simd::{self, Level};
use march::March;
pub use march::TERMINATION;
pub use storage::RenderVolume;

/// Casts `camera`'s rays through `volume` into `canvas`: the fast casters' one entry point. The
/// rays caster, or the slice caster where `params.caster` asks; at the canvas's SIMD level
/// ([`Canvas::at_level`], else the active one). Renders what [`crate::render_reference`] renders.
/// The canvas keeps the frame and the count of samples evaluated ([`Canvas::samples`]).
pub fn cast<'c>(
    volume: &RenderVolume,
    camera: &Camera,
    params: &RenderParams,
    canvas: &'c mut Canvas,
    progress: &dyn Progress,
) -> Result<&'c Image> {
    let level = canvas.level.unwrap_or_else(simd::active);
    canvas.samples = 0;
    canvas.samples = cast_at(volume, camera, params, level, progress, canvas)?;
    Ok(&canvas.image)
}

/// A frame's buffers, for a caller that casts frame after frame (the viewer, a benchmark):
/// [`cast`] reuses them while the frames keep their size, so that such frames touch no
/// fresh pages, which the kernel would zero first (about a tenth of a 256^3 slice frame, `perf`).
/// It holds at most one frame's memory: the image, and the slice caster's intermediate images;
/// and, made by [`Canvas::for_many_frames`], a copy of one volume's voxels.
#[derive(Default)]
pub struct Canvas {
    /// The last frame cast.
    pub image: Image,
    /// Spare buffers for the slice caster's intermediate images.
    intermediate: Vec<Vec<f32>>,
    /// Whether the slice caster may keep the voxels transposed for views along x.
    keeps_along_x: bool,
    /// Those voxels, and the [`RenderVolume::id`] of the volume they are of.
    along_x: Option<(u64, Vec<[u16; 4]>)>,
    /// The SIMD level to cast at, where not the active one.
    level: Option<Level>,
    /// The samples the last frame evaluated.
    samples: u64,
}

impl std::fmt::Debug for Canvas {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Canvas")
            .field("image", &(self.image.width, self.image.height))
            .field("intermediate", &self.intermediate.iter().map(Vec::len).collect::<Vec<_>>())
            .field("keeps_along_x", &self.keeps_along_x)
            .field("along_x", &self.along_x.as_ref().map(|(id, voxels)| (id, voxels.len())))
            .field("level", &self.level)
            .field("samples", &self.samples)
            .finish()
    }
}

impl Canvas {
    /// A canvas for many frames of one volume, as a viewer casts them. The slice caster keeps in
    /// it, beside the frame, a copy of the volume's voxels with rows along y, made on the first
    /// frame with rays along x and only where memory holds it twice over: views along x then
    /// cost what views along y and z do, rather than 1.4-1.7 times as much (`BENCHMARKS.md`). The
    /// images are the same bits either way. A frame of the rays caster gives the copy back.
    pub fn for_many_frames() -> Canvas {
        Canvas { keeps_along_x: true, ..Canvas::default() }
    }

    /// A canvas whose frames are cast at `level` (one the CPU supports; others fall back to
    /// scalar): for comparing the levels, which give the same bits.
    pub fn at_level(level: Level) -> Canvas {
        Canvas { level: Some(level), ..Canvas::default() }
    }

    /// The samples the last frame evaluated over all rays (those not skipped as empty or past
    /// early termination): the denominator of cycles per sample.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    /// The copy of `volume`'s voxels along x this canvas keeps, taken out of it; made now if it
    /// keeps one, has none of this volume's and a frame `wants` it.
    fn take_voxels_along_x(&mut self, volume: &RenderVolume, wants: bool) -> Option<Vec<[u16; 4]>> {
        if !self.keeps_along_x {
            return None;
        }
        // Another volume's copy is freed here, before this one's is made.
        if let Some((id, voxels)) = self.along_x.take()
            && id == volume.id
        {
            return Some(voxels);
        }
        let bytes = std::mem::size_of_val(&volume.voxels[..]) as u64;
        // A speed-up, never a reason to fail: made only where as much again stays free.
        let fits = || crate::sys::sysmem::available_bytes().is_some_and(|free| free / 2 >= bytes);
        if wants && fits() { volume.voxels_along_x().ok() } else { None }
    }

    /// Keeps `voxels`, `volume`'s copy along x, for the next frame.
    fn keep_voxels_along_x(&mut self, volume: &RenderVolume, voxels: Option<Vec<[u16; 4]>>) {
        self.along_x = voxels.map(|voxels| (volume.id, voxels));
    }

    /// The image's pixels for a `width` x `height` frame: the last frame's, if it had that size
    /// (their values are left for the caster to overwrite), otherwise fresh ones.
    fn pixels(&mut self, width: u32, height: u32) -> Result<&mut [[f32; 4]]> {
        let len = width as usize * height as usize;
        if self.image.pixels.len() != len {
            // The old frame goes first, so that the two are never held at once.
            self.image.pixels = Vec::new();
            self.image.pixels = crate::sys::alloc::filled(len, [0.0f32; 4], "the image")?;
        }
        (self.image.width, self.image.height) = (width, height);
        Ok(&mut self.image.pixels)
    }
}

/// [`cast`] at `level`, returning the samples evaluated.
fn cast_at(
    volume: &RenderVolume,
    camera: &Camera,
    params: &RenderParams,
    level: Level,
    progress: &dyn Progress,
    canvas: &mut Canvas,
) -> Result<u64> {
    params.validate()?;
    let rays = RayGenerator::new(camera, params.width, params.height)?;
    if params.caster == Caster::Slices {
        return slices::render(volume, &rays, params, level, progress, canvas);
    }
    let (width, height) = (params.width as usize, params.height as usize);
    // The rays need no intermediate images nor the copy along x: a slice frame's are given back.
    canvas.intermediate = Vec::new();
    canvas.along_x = None;
    let pixels = canvas.pixels(params.width, params.height)?;
    let blend = Blend::for_step(params.step);
    // With fronts the shaded samples are in the density's units; otherwise in quantised units,
    // whose scales fold into the blending factors.
    let (colour, alpha) = if volume.has_fronts() {
        ([blend.colour; 4], blend.alpha)
    } else {
        (volume.scale.map(|s| s * blend.colour), volume.scale[3] * blend.alpha)
    };
    let alpha = params.channel_opacity().map(|k| alpha * k);
    let march = March {
        volume,
        step: params.step,
        colour,
        alpha,
        detail: Modulation::new(params.detail)?.map(|m| (m, m.texels_per_voxel(volume.size))),
        front_length: params.fronts * crate::render::fronts::FRONT_LENGTH,
    };
    const BAND: usize = 8;
    progress.start(Stage::Render, height.div_ceil(BAND) as u64);
    let samples: u64 = pixels
        .par_chunks_mut(width * BAND)
        .enumerate()
        .map(|(band, rows)| {
            let rows_here = rows.len() / width;
            let mut samples = 0u64;
            let (mut setups, mut results) =
                (Vec::with_capacity(BAND * BAND), vec![([0.0; 4], 0); BAND * BAND]);
            // Tiles of 8x8 pixels keep neighbouring rays, which read the same voxels, together.
            for tile_x in (0..width).step_by(BAND) {
                let columns = tile_x..(tile_x + BAND).min(width);
                setups.clear();
                for r in 0..rows_here {
                    let j = (band * BAND + r) as u32;
                    for i in columns.clone() {
                        let offset = if params.jitter { jitter_offset(i as u32, j) } else { 0.5 };
                        setups.push(march.setup(rays.eye(), rays.direction(i as u32, j), offset));
                    }
                }
                march.tile(level, &setups, &mut results);
                let mut tile = results.iter();
                for r in 0..rows_here {
                    for i in columns.clone() {
                        let &(pixel, evaluated) = tile.next().expect("one result a pixel");
                        rows[r * width + i] = pixel;
                        samples += u64::from(evaluated);
                    }
                }
            }
            progress.advance(1);
            samples
        })
        .sum();
    progress.finish();
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use glam::Vec3;

    use super::*;
    use crate::bake::Bands;
    use crate::grid::Emission;
    use crate::grid::Volume;
    use crate::params::Preset;
    use crate::sys::compare::psnr_u8;
    use crate::sys::progress::Silent;

    /// [`cast`] at `level` into a fresh canvas: the frame and the samples it evaluated.
    pub(crate) fn cast_once(
        volume: &RenderVolume,
        camera: &Camera,
        params: &RenderParams,
        level: Level,
    ) -> (Image, u64) {
        let mut canvas = Canvas::at_level(level);
        cast(volume, camera, params, &mut canvas, &Silent).unwrap();
        let samples = canvas.samples();
        (canvas.image, samples)
    }

    /// [`cast`] at `level` into `canvas`, kept from frame to frame: the samples evaluated.
    pub(crate) fn cast_into_at(
        volume: &RenderVolume,
        camera: &Camera,
        params: &RenderParams,
        level: Level,
        canvas: &mut Canvas,
    ) -> u64 {
        canvas.level = Some(level);
        cast(volume, camera, params, canvas, &Silent).unwrap();
        canvas.samples()
    }

    fn scene(size: usize) -> Emission {
        let gas =
            crate::generate(&crate::GasParams { size, ..crate::GasParams::default() }, &Silent).unwrap();
        crate::bake(&gas, &crate::EmissionParams::default(), &Silent).unwrap()
    }

    fn to8(image: &Image, preset: Preset) -> Vec<u8> {
        crate::tonemap::to_rgb8(image, &preset.tone_params()).unwrap()
    }

    #[test]
    fn matches_the_reference_renderer() {
        let emission = scene(48);
        let fast_volume = RenderVolume::new(&emission).unwrap();
        assert!(fast_volume.empty_fraction() > 0.1, "the faded corners should be skipped");
        for preset in Preset::ALL {
            let params =
                RenderParams { width: 96, height: 72, caster: Caster::Rays, ..preset.render_params() };
            for camera in [Camera::default(), Camera { eye: Vec3::new(0.1, 0.05, 0.2), ..Camera::default() }]
            {
                let reference = crate::render_reference(
                    crate::render::Light::Baked(&emission),
                    &camera,
                    &params,
                    &Silent,
                )
                .unwrap();
                let fast = cast_once(&fast_volume, &camera, &params, simd::active()).0;
                let psnr = psnr_u8(&to8(&reference, preset), &to8(&fast, preset));
                assert!(psnr >= 45.0, "{preset:?} from {}: {psnr:.1} dB", camera.eye);
                let worst = reference
                    .pixels
                    .iter()
                    .zip(&fast.pixels)
                    .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
                    .fold(0.0f32, f32::max);
                assert!(worst < 2e-3, "{preset:?}: largest difference {worst}");
            }
        }
    }

    #[test]
    fn every_simd_level_gives_the_same_image() {
        let (density, depths, bands) = fronts_scene(32);
        // A sharpness that is no power of two is shaded sample by sample (`powf`) by every level.
        let odd = crate::render::fronts::Bands { sharpness: 3.0, ..bands };
        let volumes = [
            RenderVolume::new(&scene(32)).unwrap(),
            RenderVolume::with_fronts(&density, &depths, bands).unwrap(),
            RenderVolume::with_fronts(&density, &depths, odd).unwrap(),
        ];
        // The thesis's settings (no detail) and the default's (detail, and fronts in the second
        // volume), from outside the cloud and inside it, at a width that is not a multiple of
        // the tiles: the same pixels and the same count of samples at every level.
        let cameras = [Camera::default(), Camera { eye: Vec3::new(0.1, 0.05, 0.2), ..Camera::default() }];
        for preset in [Preset::Default, Preset::Thesis] {
            let params = RenderParams { width: 61, height: 45, ..preset.render_params() };
            for volume in &volumes {
                for camera in &cameras {
                    let scalar = cast_once(volume, camera, &params, Level::Scalar);
                    for level in crate::sys::simd::levels_under_test("every_simd_level_gives_the_same_image")
                    {
                        let image = cast_once(volume, camera, &params, level);
                        assert_eq!(image, scalar, "{preset:?}, {level:?}, fronts {}", volume.has_fronts());
                    }
                }
            }
        }
    }

    /// The default preset's gas, bands and auto-placed star: density, depths and bands.
    fn fronts_scene(size: usize) -> (crate::Density, Vec<f32>, crate::render::fronts::Bands) {
        let gas = crate::GasParams { size, ..Preset::Default.gas() };
        let density = crate::generate(&gas, &Silent).unwrap();
        let star = crate::bake::placement::auto_star(&density);
        let params = Preset::Default.emission_params().with_star(star);
        let (_, depths) = crate::bake::bake_keeping_depths(&density, &params, &Silent).unwrap();
        (density, depths, crate::render::fronts::Bands::of(&params))
    }

    #[test]
    fn fronts_match_their_reference_renderer() {
        let (density, depths, bands) = fronts_scene(40);
        let volume = RenderVolume::with_fronts(&density, &depths, bands).unwrap();
        let fronts = crate::render::Light::Fronts { density: &density, depths: &depths[..], bands };
        let preset = Preset::Default;
        // 45 dB at moderate amounts; at the default preset's (detail 1.7) 44 dB, and at the
        // largest amounts 40 dB, the bound the fast paths are held to elsewhere: the more detail,
        // the more the default tone's steep stretch (exposure 3.9) shows the 16-bit copy's
        // rounding.
        let preset_render = preset.render_params();
        let cases = [
            (0.0, 0.0, 45.0),
            (preset_render.detail, preset_render.fronts, 44.0),
            (1.6, 1.0, 45.0),
            (3.0, RenderParams::MAX_FRONTS, 40.0),
        ];
        for (detail, amount, bound) in cases {
            let params = RenderParams {
                width: 96,
                height: 72,
                detail,
                fronts: amount,
                caster: Caster::Rays,
                ..preset.render_params()
            };
            let camera = Camera { eye: Vec3::new(0.4, 0.9, 2.6), ..Camera::default() };
            let reference = crate::render_reference(fronts, &camera, &params, &Silent).unwrap();
            let fast = crate::sys::same_on_one_thread_and_three(|| {
                cast_once(&volume, &camera, &params, simd::active()).0
            });
            let psnr = psnr_u8(&to8(&reference, preset), &to8(&fast, preset));
            assert!(psnr >= bound, "detail {detail}, fronts {amount}: {psnr:.1} dB");
        }
    }

    #[test]
    fn fronts_at_render_time_are_sharper_than_baked_ones() {
        // Uniform gas lit from far along -x: the depth grows along x, 0.7 per unit, and
        // hydrogen's band ends in a front across the cube. Seen from +z, each column of pixels
        // looks through one x. Baked, the front is blurred across a voxel (a quarter of the cube
        // at 8^3); at render time it is as thin as the band's own edge.
        use crate::params::Star;
        let n = 8;
        let density = crate::Density(Volume::from_voxels(n, vec![[0.5, 0.0, 0.0, 0.03]; n * n * n]).unwrap());
        let star = Star { position: Vec3::new(-40.0, 0.0, 0.0), reach: 1.0 };
        let params = crate::EmissionParams { stars: vec![star], ..Preset::Default.emission_params() };
        let (emission, depths) = crate::bake::bake_keeping_depths(&density, &params, &Silent).unwrap();
        let render_params = RenderParams {
            width: 200,
            height: 150,
            jitter: false,
            detail: 0.0,
            fronts: 1.0,
            ..Preset::Default.render_params()
        };
        // The cube's width, 2, spans 2/2.2 of the image's.
        let camera = Camera { eye: Vec3::new(0.0, 0.0, 50.0), fov_y_degrees: 1.89, ..Camera::default() };
        // Pixels over which the row's green falls from 90 % to 10 % of its peak.
        let width_of_front = |volume: &RenderVolume| {
            let image = cast_once(volume, &camera, &render_params, simd::active()).0;
            let row: Vec<f32> = image.pixels[75 * 200..76 * 200].iter().map(|p| p[1]).collect();
            let peak = row.iter().fold(0.0f32, |m, &v| m.max(v));
            let last_above = |level: f32| row.iter().rposition(|&v| v > level * peak).unwrap();
            last_above(0.1) - last_above(0.9)
        };
        let baked = width_of_front(&RenderVolume::new(&emission).unwrap());
        let sharp =
            width_of_front(&RenderVolume::with_fronts(&density, &depths, Bands::of(&params)).unwrap());
        assert!(sharp > 0 && 3 * sharp < baked, "front {sharp} pixels wide at render time, {baked} baked");
    }

    #[test]
    fn detail_adds_structure_keeps_the_light_and_is_deterministic() {
        let volume = RenderVolume::new(&scene(32)).unwrap();
        // At amount 1: at more, the opacity's doubled contrast shadows enough of the light it
        // modulates to move the total further.
        let params = RenderParams { width: 96, height: 72, detail: 1.0, ..Preset::Default.render_params() };
        let plain_params = RenderParams { detail: 0.0, ..params.clone() };
        let plain = cast_once(&volume, &Camera::default(), &plain_params, simd::active()).0;
        let detailed = crate::sys::same_on_one_thread_and_three(|| {
            cast_once(&volume, &Camera::default(), &params, simd::active()).0
        });
        assert_ne!(plain, detailed);
        // The factors average to 1, so the total light moves by little, against a change of
        // several times that from pixel to pixel.
        let total = |image: &Image| image.pixels.iter().map(|p| f64::from(p[0] + p[1] + p[2])).sum::<f64>();
        let (a, b) = (total(&plain), total(&detailed));
        assert!((b / a - 1.0).abs() < 0.25, "total light {a} without detail, {b} with");
        let changed = plain
            .pixels
            .iter()
            .zip(&detailed.pixels)
            .filter(|(p, q)| (p[1] - q[1]).abs() > 0.05 * p[1].max(1e-6))
            .count();
        assert!(changed > plain.pixels.len() / 4, "{changed} pixels changed by 5 %");
    }

    #[test]
    fn skipping_empty_blocks_changes_nothing() {
        // A volume that is empty but for one small lit cube: most blocks are skipped, and the
        // image must equal the reference's to within quantisation.
        let n = 40;
        let mut volume = Volume::try_zeroed(n).unwrap();
        for z in 17..23 {
            for y in 9..14 {
                for x in 25..31 {
                    let i = volume.index(x, y, z);
                    volume.voxels_mut()[i] = [0.8, 0.4, 0.2, 0.3];
                }
            }
        }
        let emission = Emission(volume);
        let fast_volume = RenderVolume::new(&emission).unwrap();
        assert!(fast_volume.empty_fraction() > 0.8);
        let params = RenderParams { width: 80, height: 60, ..Preset::Thesis.render_params() };
        for eye in [Vec3::new(2.0, 1.0, 2.5), Vec3::new(-3.0, 0.2, 0.1), Vec3::new(0.3, 0.3, 0.3)] {
            let camera = Camera { eye, fov_y_degrees: 60.0, ..Camera::default() };
            let reference =
                crate::render_reference(crate::render::Light::Baked(&emission), &camera, &params, &Silent)
                    .unwrap();
            let fast = cast_once(&fast_volume, &camera, &params, simd::active()).0;
            for (a, b) in reference.pixels.iter().zip(&fast.pixels) {
                for c in 0..4 {
                    assert!((a[c] - b[c]).abs() < 1e-4, "from {eye}: {a:?} vs {b:?}");
                }
            }
        }
    }

    #[test]
    fn dense_gas_terminates_rays_without_changing_them() {
        let n = 16;
        let emission = Emission(Volume::from_voxels(n, vec![[0.5, 0.5, 0.5, 40.0]; n * n * n]).unwrap());
        let volume = RenderVolume::new(&emission).unwrap();
        let params = RenderParams { width: 8, height: 6, ..Preset::Thesis.render_params() };
        let reference = crate::render_reference(
            crate::render::Light::Baked(&emission),
            &Camera::default(),
            &params,
            &Silent,
        )
        .unwrap();
        let fast = cast_once(&volume, &Camera::default(), &params, simd::active()).0;
        for (a, b) in reference.pixels.iter().zip(&fast.pixels) {
            for c in 0..4 {
                assert!((a[c] - b[c]).abs() < 1e-3, "{a:?} vs {b:?}");
            }
        }
    }

    #[test]
    fn a_canvas_for_many_frames_keeps_one_volume_along_x_and_the_same_bytes() {
        let volumes = [RenderVolume::new(&scene(32)).unwrap(), RenderVolume::new(&scene(21)).unwrap()];
        let along_x = Camera { eye: Vec3::new(2.8, 0.3, -0.4), ..Camera::default() };
        let along_z = Camera { eye: Vec3::new(0.2, -0.3, 2.8), ..Camera::default() };
        let params =
            RenderParams { width: 48, height: 32, caster: Caster::Slices, ..Preset::Thesis.render_params() };
        let mut canvas = Canvas::for_many_frames();
        // (volume, camera, whose copy the canvas holds after the frame)
        let frames = [
            (0, &along_z, None),
            (0, &along_x, Some(0)),
            (0, &along_z, Some(0)),
            (1, &along_x, Some(1)),
            (0, &along_x, Some(0)),
        ];
        for (v, camera, kept) in frames {
            let volume = &volumes[v];
            let (fresh, samples) = cast_once(volume, camera, &params, simd::active());
            let reused = cast_into_at(volume, camera, &params, simd::active(), &mut canvas);
            assert!(canvas.image == fresh && reused == samples, "volume {v} from {}", camera.eye);
            // Where the memory left cannot be read, no copy is made (the same bytes all the same).
            let kept = kept.filter(|_| crate::sys::sysmem::available_bytes().is_some());
            let kept_id = canvas.along_x.as_ref().map(|(id, _)| *id);
            assert_eq!(kept_id, kept.map(|k: usize| volumes[k].id), "volume {v} from {}", camera.eye);
        }
        // A frame of the rays gives the copy back, and a canvas for one frame keeps none.
        let rays = RenderParams { caster: Caster::Rays, ..params.clone() };
        cast_into_at(&volumes[0], &along_x, &rays, simd::active(), &mut canvas);
        assert!(canvas.along_x.is_none());
        let mut once = Canvas::default();
        cast_into_at(&volumes[0], &along_x, &params, simd::active(), &mut once);
        assert!(once.along_x.is_none());
    }

    #[test]
    fn a_reused_canvas_gives_the_fresh_frames_bytes() {
        let volume = RenderVolume::new(&scene(32)).unwrap();
        let inside = Camera { eye: Vec3::new(0.1, -0.2, 0.3), ..Camera::default() };
        for caster in Caster::ALL {
            let base = RenderParams { caster, detail: 0.0, fronts: 0.0, ..Preset::Thesis.render_params() };
            let mut canvas = Canvas::default();
            // Views that fall into different regions, and sizes that grow and shrink, so that a
            // stale pixel or buffer would show.
            let views = [
                (Camera::default(), (40, 30)),
                (inside.clone(), (40, 30)),
                (Camera::default(), (40, 30)),
                (Camera::default(), (64, 20)),
                (inside.clone(), (17, 9)),
                (Camera::default(), (64, 20)),
            ];
            // Each view at the scalar level and at the CPU's, one after the other into the canvas.
            for ((camera, (width, height)), level) in
                views.into_iter().flat_map(|view| [(view.clone(), Level::Scalar), (view, simd::active())])
            {
                let params = RenderParams { width, height, ..base.clone() };
                let (fresh, samples) = cast_once(&volume, &camera, &params, level);
                let reused = cast_into_at(&volume, &camera, &params, level, &mut canvas);
                // Not assert_eq: a failure would print every pixel.
                assert!(
                    canvas.image == fresh && reused == samples,
                    "{caster:?} at {width}x{height}, {level:?}"
                );
            }
        }
    }
}
