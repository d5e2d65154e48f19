//! Every public entry point of the library, given NaN, infinite and extreme values: it returns
//! an error or a finite, bounded answer, and never panics. Index accessors (`Volume::voxel`,
//! `Image::pixel`) are the exception, and panic out of range as slices do.

use nebula::bake::{exact, schedule, sweep};
use nebula::gas::grid_fbm::{GridFbm, Scratch};
use nebula::gas::noise::{Fbm, ImprovedNoise, octave_count};
use nebula::grid::{Density, Emission, Volume, intersect_cube, voxel_centre};
use nebula::render::camera::RayGenerator;
use nebula::render::fast::{self, Canvas, RenderVolume};
use nebula::render::{Blend, Image, sample_count};
use nebula::sys::simd::Level;
use nebula::{
    Camera, EmissionParams, GasParams, Preset, Ramp, RenderParams, Silent, ToneMap, ToneParams, Vec3, Vec4,
};

const WILD: [f32; 7] = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, f32::MAX, -f32::MAX, 1e-40, -0.0];

fn wild_points() -> Vec<Vec3> {
    let mut points = Vec::new();
    for &w in &WILD {
        points.push(Vec3::new(w, 0.0, 0.0));
        points.push(Vec3::new(0.1, w, -0.2));
        points.push(Vec3::splat(w));
    }
    points
}

fn small_gas() -> Density {
    nebula::generate(&GasParams { size: 12, ..GasParams::default() }, &Silent).unwrap()
}

fn uniform(value: [f32; 4]) -> Volume {
    Volume::from_voxels(8, vec![value; 512]).unwrap()
}

#[test]
fn generation_refuses_wild_parameters() {
    for &w in &WILD {
        for params in [
            GasParams { base_frequency: w, ..GasParams::default() },
            GasParams { fade_radius: w, ..GasParams::default() },
            GasParams { density_scale: [1.0, w, 1.0, 1.0], ..GasParams::default() },
        ] {
            let valid = params.validate().is_ok();
            let small = GasParams { size: 8, ..params };
            assert_eq!(nebula::generate(&small, &Silent).is_ok(), valid && small.validate().is_ok());
            assert_eq!(nebula::gas::generate_reference(&small, &Silent).is_ok(), small.validate().is_ok());
            for level in Level::ALL {
                assert_eq!(
                    nebula::gas::generate_at(&small, level, &Silent).is_ok(),
                    small.validate().is_ok()
                );
            }
        }
    }
    for size in [0, 1, 7, usize::MAX, 1 << 40] {
        assert!(
            nebula::generate(&GasParams { size, ..GasParams::default() }, &Silent).is_err(),
            "size {size}"
        );
    }
}

#[test]
fn noise_and_octaves_take_any_number() {
    let noise = ImprovedNoise::from_seed(3);
    let fbm = Fbm::new(3, 4);
    for &w in &WILD {
        let v = noise.sample(w, 0.5, -w);
        assert!(v.is_nan() || v.abs() <= 1.5, "{w}: {v}");
        let f = fbm.sample([w, w, 0.25]);
        assert!(!f.is_finite() || f.abs() <= 3.0, "{w}: {f}");
        for size in [0, 1, 8, usize::MAX] {
            let _ = octave_count(size, w);
        }
        // A distance is never negative; any other value fades into [0, 1].
        let fade = nebula::gas::fade(w.abs(), 1.0);
        assert!(fade.is_nan() || (0.0..=1.0).contains(&fade), "{w}: {fade}");
    }
    let grid = GridFbm::new(&fbm, 8, f32::NAN);
    let mut out = vec![0.0; 64];
    grid.slice(3, &mut out, &mut Scratch::default(), Level::Scalar);
    assert!(Fbm::new(1, 0).sample([0.5, 0.5, 0.5]).is_finite());
}

#[test]
fn volumes_and_the_cube_take_any_point() {
    let volume = uniform([1.0, 0.5, 0.25, 0.0]);
    for p in wild_points() {
        let s = volume.sample(p);
        assert!(s == Vec4::ZERO || s.is_finite(), "{p}: {s}");
        let _ = intersect_cube(p, Vec3::Z);
        let _ = intersect_cube(Vec3::ZERO, p);
        assert!(exact::columns_exact(&volume, p, Vec3::ZERO).is_finite(), "{p}");
        assert!(exact::columns_exact(&volume, Vec3::ZERO, p).is_finite(), "{p}");
    }
    assert!(voxel_centre(usize::MAX, 1).is_finite());
    for size in [0, 1, usize::MAX] {
        assert!(Volume::try_zeroed(size).is_err());
        assert!(Volume::from_voxels(size, Vec::new()).is_err());
    }
    assert!(Volume::from_voxels(8, vec![[0.0; 4]; 511]).is_err());
}

#[test]
fn bakes_refuse_wild_stars_and_ramps() {
    let gas = small_gas();
    for star in wild_points() {
        let params = EmissionParams::default().with_star(star);
        let valid = params.validate().is_ok();
        for method in nebula::BakeMethod::ALL {
            assert_eq!(
                nebula::bake(&gas, &EmissionParams { method, ..params.clone() }, &Silent).is_ok(),
                valid
            );
        }
        assert_eq!(sweep::optical_depths(&gas, star).is_ok(), valid, "{star}");
        assert_eq!(exact::optical_depths_exact(&gas, star).is_ok(), valid, "{star}");
        assert_eq!(schedule::octants(12, star).is_ok(), valid, "{star}");
    }
    for &reach in &WILD {
        let stars = vec![nebula::Star { position: nebula::Vec3::ZERO, reach }; 2];
        let params = EmissionParams { stars, ..EmissionParams::default() };
        let valid = params.validate().is_ok();
        assert_eq!(valid, (nebula::Star::MIN_REACH..=nebula::Star::MAX_REACH).contains(&reach), "{reach}");
        for method in nebula::BakeMethod::ALL {
            assert_eq!(
                nebula::bake(&gas, &EmissionParams { method, ..params.clone() }, &Silent).is_ok(),
                valid
            );
        }
    }
    for &w in &WILD {
        let ramp = Ramp { a: w, b: 0.4 };
        let params = EmissionParams { oxygen: ramp, ..EmissionParams::default() };
        assert!(nebula::bake(&gas, &params, &Silent).is_err() || ramp.a < ramp.b, "{w}");
        assert!(ramp.strength(w).is_nan() || (0.0..=1.0).contains(&ramp.strength(w)));
    }
    // Dense or wild gas is baked, and the star placed in it, without panicking.
    for &w in &WILD {
        let density = Density(uniform([w, 0.5, w, w]));
        let _ = nebula::bake(&density, &EmissionParams::default(), &Silent);
        let star = nebula::bake::placement::auto_star(&density);
        assert!(star.length() <= nebula::bake::placement::SEARCH_RADIUS, "{w}: {star}");
    }
}

#[test]
fn the_gpu_schedule_refuses_what_it_cannot_lay_out() {
    for size in [0, 1, usize::MAX] {
        assert!(schedule::octants(size, Vec3::ZERO).is_err(), "size {size}");
    }
    let (_, _, octants) = schedule::octants(8, Vec3::new(500.0, -500.0, 0.3)).unwrap();
    assert!(!schedule::dispatches(&octants).is_empty());
    for octant in &octants {
        for layer in [0, 7, u32::MAX] {
            for phase in [0, 1, 2, 3, u32::MAX] {
                let _ = schedule::phase_size(octant, layer, phase);
                for t in [0, 1, u32::MAX] {
                    let _ = schedule::layer_voxel(octant.lens(), octant.shift, layer, phase, t);
                }
            }
        }
    }
    assert!(schedule::dispatches(&[]).is_empty());
}

#[test]
fn renders_refuse_wild_cameras_and_steps() {
    let emission = nebula::bake(&small_gas(), &EmissionParams::default(), &Silent).unwrap();
    let fast_volume = RenderVolume::new(&emission).unwrap();
    let base = RenderParams { width: 8, height: 6, ..Preset::Default.render_params() };
    let mut cameras = Vec::new();
    for p in wild_points() {
        cameras.push(Camera { eye: p, ..Camera::default() });
        cameras.push(Camera { target: p, ..Camera::default() });
        cameras.push(Camera { up: p, ..Camera::default() });
    }
    for &w in &WILD {
        cameras.push(Camera { fov_y_degrees: w, ..Camera::default() });
    }
    for camera in cameras {
        let valid = camera.validate().is_ok();
        assert_eq!(
            nebula::render_reference(nebula::render::Light::Baked(&emission), &camera, &base, &Silent)
                .is_ok(),
            valid,
            "{camera:?}"
        );
        assert_eq!(
            fast::cast(&fast_volume, &camera, &base, &mut Canvas::default(), &Silent).is_ok(),
            valid,
            "{camera:?}"
        );
        assert_eq!(RayGenerator::new(&camera, 8, 6).is_ok(), valid, "{camera:?}");
    }
    for &w in &WILD {
        let params = RenderParams { step: w, ..base.clone() };
        assert!(
            nebula::render_reference(
                nebula::render::Light::Baked(&emission),
                &Camera::default(),
                &params,
                &Silent
            )
            .is_err(),
            "step {w}"
        );
        assert!(
            fast::cast(
                &fast_volume,
                &Camera::default(),
                &params,
                &mut Canvas::at_level(Level::Avx512),
                &Silent
            )
            .is_err()
        );
        let _ = Blend::for_step(w);
        let _ = sample_count(w, w, w);
        let _ = sample_count(2.0, 1e-30, 0.5);
    }
    for (width, height) in [(0, 6), (8, 0), (u32::MAX, 1), (1, u32::MAX)] {
        let params = RenderParams { width, height, ..base.clone() };
        assert!(
            nebula::render_reference(
                nebula::render::Light::Baked(&emission),
                &Camera::default(),
                &params,
                &Silent
            )
            .is_err()
        );
        assert!(
            fast::cast(&fast_volume, &Camera::default(), &params, &mut Canvas::default(), &Silent).is_err()
        );
        // A ray generator holds no pixels: any size is fine for it.
        let _ = RayGenerator::new(&Camera::default(), width, height);
    }
    // Wild emission values are rendered and framed, not panicked over.
    for &w in &WILD {
        let wild = Emission(uniform([w, 1.0, w, w]));
        let _ = nebula::render::framing::frame(
            nebula::render::Light::Baked(&wild),
            &Camera::default(),
            w,
            nebula::params::Framing::Whole,
        );
        let _ = nebula::render::framing::frame(
            nebula::render::Light::Baked(&emission),
            &Camera::default(),
            w,
            nebula::params::Framing::Fill,
        );
        let t = nebula::render::stars::transmittance(&wild, Vec3::splat(w), Vec3::ZERO, w);
        assert!(t.is_nan() || (0.0..=1.0).contains(&t), "{w}: {t}");
        let _ = nebula::render::stars::blackbody_rgb(w);
        let mut image = Image { width: 4, height: 3, pixels: vec![[w; 4]; 12] };
        let field = nebula::render::stars::star_field(5);
        let _ = nebula::render::stars::draw_field(&mut image, &field, &Camera::default(), &[]);
        let star = nebula::render::stars::EmbeddedStar { position: Vec3::splat(w), flux: w, colour: [w; 3] };
        let _ = nebula::render::stars::draw_embedded(&mut image, &[(star, w)], &Camera::default(), &[]);
        let _ = RenderVolume::new(&wild)
            .map(|v| fast::cast(&v, &Camera::default(), &base, &mut Canvas::default(), &Silent).is_ok());
        let _ =
            nebula::render_reference(nebula::render::Light::Baked(&wild), &Camera::default(), &base, &Silent);
        // Render-time fronts over wild densities and depths, and wild amounts.
        let gas = Density(uniform([w, 1.0, w, w]));
        let depths = vec![w; 8usize.pow(3)];
        let bands = nebula::bake::Bands::of(&Preset::Default.emission_params());
        let params = RenderParams { fronts: w, ..base.clone() };
        assert_eq!(params.validate().is_ok(), (0.0..=RenderParams::MAX_FRONTS).contains(&w), "fronts {w}");
        for params in [&base, &params] {
            let _ = RenderVolume::with_fronts(&gas, &depths, bands)
                .map(|v| fast::cast(&v, &Camera::default(), params, &mut Canvas::default(), &Silent).is_ok());
            let fronts = nebula::render::Light::Fronts { density: &gas, depths: &depths[..], bands };
            let _ = nebula::render_reference(fronts, &Camera::default(), params, &Silent);
        }
    }
    // Depths that do not match the density are refused, not read out of bounds.
    let gas = small_gas();
    let bands = nebula::bake::Bands::of(&EmissionParams::default());
    for len in [0, 7, 9usize.pow(3)] {
        let depths = vec![0.1; len];
        assert!(RenderVolume::with_fronts(&gas, &depths, bands).is_err(), "{len} depths");
        let fronts = nebula::render::Light::Fronts { density: &gas, depths: &depths[..], bands };
        assert!(nebula::render_reference(fronts, &Camera::default(), &base, &Silent).is_err());
    }
}

#[test]
fn tone_mapping_refuses_wild_exposures_and_maps_wild_light() {
    let image =
        Image { width: 2, height: 1, pixels: vec![[f32::NAN, f32::INFINITY, -1.0, 0.5], [f32::MAX; 4]] };
    for tone_map in ToneMap::ALL {
        for &w in &WILD {
            let params = ToneParams { exposure: w, tone_map, srgb: true, dither: true, meter: false };
            assert_eq!(nebula::tonemap::to_rgb8(&image, &params).is_ok(), params.validate().is_ok());
            let mapped = nebula::tonemap::tone_pixel([w, 0.5, -w], &ToneParams { exposure: 1.0, ..params });
            assert!(
                mapped.iter().all(|v| v.is_nan() || (0.0..=1.0).contains(v)),
                "{tone_map:?} {w}: {mapped:?}"
            );
        }
        let params = ToneParams { exposure: 1.0, tone_map, srgb: false, dither: false, meter: false };
        assert_eq!(nebula::tonemap::to_rgb8(&image, &params).unwrap().len(), 6);
    }
    assert_eq!(nebula::tonemap::quantise(f32::NAN), 0);
    assert_eq!(nebula::tonemap::quantise(f32::INFINITY), 255);
}

#[test]
fn measures_and_estimates_take_extremes() {
    assert!(
        nebula::sys::compare::psnr_u8(&[], &[]).is_nan()
            || nebula::sys::compare::psnr_u8(&[], &[]).is_infinite()
    );
    let _ = nebula::sys::compare::psnr_u8(&[1, 2, 3], &[1]);
    let _ = nebula::sys::compare::mean_abs_diff([f32::NAN], [1.0]);
    for size in [0, 1, usize::MAX] {
        for peak in [
            nebula::memory::Peak::TwoVolumes,
            nebula::memory::Peak::VolumeAndRenderCopy,
            nebula::memory::Peak::DensityAndFrontsCopy,
        ] {
            let _ = nebula::memory::job_bytes(size, peak, Some((u32::MAX, u32::MAX)));
        }
        let _ = RenderVolume::bytes(size);
        let _ = RenderVolume::bytes_with_fronts(size);
        let _ = nebula::grid::volume_bytes(size);
    }
    assert!(!nebula::human_bytes(u64::MAX).is_empty());
}
