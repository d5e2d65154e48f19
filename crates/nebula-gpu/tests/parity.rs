//! Every GPU stage against its CPU reference, on a real device (a hardware GPU, or Mesa's lavapipe
//! on CI). Without an adapter these tests report themselves skipped, unless NEBULA_REQUIRE_GPU=1,
//! under which a missing adapter is a failure.

use nebula::render::fast::RenderVolume;
use nebula::sys::compare::psnr_u8;
use nebula::{
    BakeMethod, Camera, EmissionParams, GasParams, Preset, Ramp, RenderParams, Silent, Star, ToneMap,
    ToneParams, Vec3,
};
use nebula_gpu::{Gpu, Light};

fn gpu() -> Option<Gpu> {
    match Gpu::headless() {
        Ok(gpu) => {
            let info = gpu.adapter();
            eprintln!("GPU: {} ({:?}, {:?})", info.name, info.backend, info.device_type);
            Some(gpu)
        }
        Err(e) => {
            let test = std::thread::current().name().unwrap_or("a GPU test").to_string();
            nebula_testkit::skip(&test, &e.to_string(), nebula_testkit::REQUIRE_GPU);
            None
        }
    }
}

/// The fast CPU caster's frame.
/// The CPU's twin of the GPU's cast: its rays, whatever caster the preset names.
fn cast_on_cpu(volume: &RenderVolume, camera: &Camera, params: &RenderParams) -> nebula::Image {
    let mut canvas = nebula::render::fast::Canvas::default();
    let rays = RenderParams { caster: nebula::Caster::Rays, ..params.clone() };
    nebula::render::fast::cast(volume, camera, &rays, &mut canvas, &Silent).unwrap();
    canvas.image
}

fn differences(a: &nebula::Volume, b: &nebula::Volume) -> (f32, f32) {
    differences_in(a, b, 0..4)
}

/// Largest and mean absolute difference over the given channels.
fn differences_in(a: &nebula::Volume, b: &nebula::Volume, channels: std::ops::Range<usize>) -> (f32, f32) {
    let (mut worst, mut sum, mut count) = (0.0f32, 0.0f64, 0usize);
    for (x, y) in a.voxels().iter().zip(b.voxels()) {
        for c in channels.clone() {
            let d = (x[c] - y[c]).abs();
            worst = worst.max(d);
            sum += f64::from(d);
            count += 1;
        }
    }
    (worst, (sum / count as f64) as f32)
}

fn thesis(width: u32, height: u32) -> RenderParams {
    RenderParams { width, height, ..Preset::Thesis.render_params() }
}

fn to8(image: &nebula::Image) -> Vec<u8> {
    nebula::tonemap::to_rgb8(image, &Preset::Thesis.tone_params()).unwrap()
}

#[test]
fn generation_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    for (size, seed, gain, contrast, coupling, ridges, warp) in [
        (32, 7, 0.5, 0.0, 0.0, 0.0, 0.0),
        (24, 123456789, 0.5, 0.0, 0.0, 0.0, 0.0),
        (24, 8, 0.8, 3.0, 0.0, 0.0, 0.0),
        (24, 9, 0.6, 6.0, 0.8, 0.1, 0.0),
        (24, 10, 0.6, 0.0, 0.0, 1.0, 0.0),
        (24, 11, 0.6, 2.0, 0.8, 0.1, 0.3),
    ] {
        let params = GasParams { size, seed, gain, contrast, coupling, ridges, warp, ..GasParams::default() };
        let cpu = nebula::generate(&params, &Silent).unwrap();
        let on_gpu = gpu.download(&gpu.generate(&params).unwrap()).unwrap();
        let (worst, mean) = differences(&cpu.0, &on_gpu);
        eprintln!("generation, {size}^3: largest difference {worst:.2e}, mean {mean:.2e}");
        // Half precision alone rounds to within 2^-12 of the value (2.4e-4 on [0, 1]); the noise
        // itself agrees to ~1e-6. With contrast, densities exceed 1 and the bound grows with them.
        let peak = cpu.0.channel_range().iter().map(|r| r.1).fold(1.0f32, f32::max);
        assert!(worst < 1e-3 * peak, "size {size}: largest difference {worst} (peak {peak})");
        assert!(mean < 1e-4, "size {size}: mean difference {mean}");
    }
}

#[test]
fn bake_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 40, seed: 3, ..GasParams::default() }, &Silent).unwrap();
    // Both bake the same half-precision gas, so that what differs is only the arithmetic.
    let on_gpu = gpu.upload(&gas.0).unwrap();
    let rounded = nebula::Density(gpu.download(&on_gpu).unwrap());
    // Inside; on voxel-centre planes (grid coordinate 20 of 40: world 0.025); outside on one
    // side; outside off a corner.
    let stars = [
        Vec3::ZERO,
        Vec3::new(0.31, -0.22, 0.13),
        Vec3::new(0.025, 0.025, -0.475),
        Vec3::new(2.5, 0.4, -0.1),
        Vec3::new(3.0, 2.5, -2.0),
        // In the cube's outer half voxel (grid x = -0.25 of 40).
        Vec3::new(-1.0 + 0.25 / 20.0, 0.1, 0.2),
    ];
    let single = stars.map(|star| vec![Star::at(star)]);
    // Several stars, of several reaches, combined alike.
    let several = vec![
        Star { position: stars[1], reach: 0.7 },
        Star { position: stars[3], reach: 2.5 },
        Star::at(Vec3::new(-0.4, 0.3, 0.2)),
    ];
    for stars in single.into_iter().chain([several]) {
        let params = EmissionParams { stars: stars.clone(), ..EmissionParams::default() };
        let cpu = nebula::bake(&rounded, &params, &Silent).unwrap();
        let baked = gpu.download(&gpu.bake(&on_gpu, &params).unwrap()).unwrap();
        let (worst, mean) = differences(&cpu.0, &baked);
        eprintln!("bake, stars {stars:?}: largest difference {worst:.2e}, mean {mean:.2e}");
        assert!(worst < 5e-3, "stars {stars:?}: largest difference {worst}");
        assert!(mean < 2e-4, "stars {stars:?}: mean difference {mean}");
    }
    // Every palette, and custom colours, colour the elements alike on both.
    let custom = Some([[0.9, 0.2, 0.1], [0.1, 0.7, 0.9], [0.6, 0.3, 0.0]]);
    let palettes =
        nebula::Palette::ALL.map(|palette| EmissionParams { palette, ..EmissionParams::default() });
    // And sharper bands.
    let others = [
        EmissionParams { colours: custom, ..EmissionParams::default() },
        EmissionParams { sharpness: 8.0, ..EmissionParams::default() },
    ];
    for params in palettes.into_iter().chain(others) {
        let cpu = nebula::bake(&rounded, &params, &Silent).unwrap();
        let baked = gpu.download(&gpu.bake(&on_gpu, &params).unwrap()).unwrap();
        let (worst, _) = differences(&cpu.0, &baked);
        assert!(worst < 5e-3, "{:?} {:?}: largest difference {worst}", params.palette, params.colours);
    }
}

#[test]
fn the_physical_bake_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 40, seed: 5, ..GasParams::default() }, &Silent).unwrap();
    let on_gpu = gpu.upload(&gas.0).unwrap();
    let rounded = nebula::Density(gpu.download(&on_gpu).unwrap());
    let physical = |stars: Vec<Star>, photons: Vec<f64>, age: Option<f64>| EmissionParams {
        stars,
        model: nebula::Model::Physical,
        physical: nebula::PhysicalParams {
            cube_size_pc: 16.0,
            ionizing_photons: photons,
            age,
            ..nebula::PhysicalParams::default()
        },
        ..EmissionParams::default()
    };
    let cases = [
        // At equilibrium: inside, off a corner outside, in the outer half voxel.
        physical(vec![Star::at(Vec3::new(0.1, -0.05, 0.02))], vec![5e48], None),
        physical(vec![Star::at(Vec3::new(2.5, 0.4, -0.1))], vec![5e49], None),
        physical(vec![Star::at(Vec3::new(-1.0 + 0.25 / 20.0, 0.1, 0.2))], vec![5e48], None),
        // On its way out, 2000 years (1.6 recombination times at 100 cm^-3) after the star
        // turned on.
        physical(vec![Star::at(Vec3::ZERO)], vec![5e48], Some(0.002)),
        // Two stars whose regions meet.
        physical(
            vec![Star::at(Vec3::new(-0.3, 0.0, 0.0)), Star::at(Vec3::new(0.3, 0.1, 0.0))],
            vec![3e48, 2e48],
            None,
        ),
    ];
    for params in cases {
        let cpu = nebula::bake(&rounded, &params, &Silent).unwrap();
        let baked = gpu.download(&gpu.bake(&on_gpu, &params).unwrap()).unwrap();
        let (worst, mean) = differences(&cpu.0, &baked);
        let lit = cpu.0.voxels().iter().filter(|v| v[0] + v[1] + v[2] > 1e-3).count();
        eprintln!(
            "physical bake, stars {:?}, age {:?}: {lit} voxels lit, largest difference {worst:.2e}, mean {mean:.2e}",
            params.stars.iter().map(|s| s.position).collect::<Vec<_>>(),
            params.physical.age
        );
        assert!(lit > 1000, "the case lights {lit} voxels");
        // The light is stored in half precision (2^-11 relative); the transfer agrees far closer.
        assert!(worst < 5e-3, "largest difference {worst}");
        assert!(mean < 1e-4, "mean difference {mean}");
    }
}

#[test]
fn baked_optical_depths_match_the_cpu() {
    // With the default ramps most voxels lie beyond every band (x > 0.4) and emit nothing on
    // either side, hiding depth errors there. Ramps spanning the volume's whole range of depths
    // make every voxel's colour depend on its depth.
    let Some(gpu) = gpu() else { return };
    // The widest fade leaves gas at the faces, where a star in the outer half voxel reads it.
    let params = GasParams { size: 40, seed: 8, fade_radius: 3f32.sqrt(), ..GasParams::default() };
    let gas = nebula::generate(&params, &Silent).unwrap();
    let on_gpu = gpu.upload(&gas.0).unwrap();
    let rounded = nebula::Density(gpu.download(&on_gpu).unwrap());
    for star in [Vec3::new(0.1, -0.3, 0.2), Vec3::new(-2.0, 0.5, 0.3), Vec3::new(0.2, 1.0 - 0.3 / 20.0, -0.1)]
    {
        let depths = nebula::bake::sweep::optical_depths(&rounded, star).unwrap();
        let deepest = depths.iter().fold(0.0f32, |m, &x| m.max(x)) * 1.05;
        assert!(deepest > 1.0, "a test gas this thin proves little: deepest {deepest}");
        let ramp = |a: f32, b: f32| Ramp { a: a * deepest, b: b * deepest };
        let params = EmissionParams {
            stars: vec![Star::at(star)],
            oxygen: ramp(-1.0, 1.0),
            hydrogen: ramp(0.0, 1.0),
            sulfur: ramp(0.25, 1.0),
            ..EmissionParams::default()
        };
        let cpu = nebula::bake(&rounded, &params, &Silent).unwrap();
        let baked = gpu.download(&gpu.bake(&on_gpu, &params).unwrap()).unwrap();
        let (worst, mean) = differences_in(&cpu.0, &baked, 0..3);
        eprintln!("bake across all depths, star {star}: largest difference {worst:.2e}, mean {mean:.2e}");
        assert!(worst < 5e-3, "star {star}: largest difference {worst}");
        assert!(mean < 2e-4, "star {star}: mean difference {mean}");
    }
}

#[test]
fn the_exact_bake_is_refused_on_the_gpu() {
    let Some(gpu) = gpu() else { return };
    let gas = gpu.generate(&GasParams { size: 16, ..GasParams::default() }).unwrap();
    let params = EmissionParams { method: BakeMethod::Exact, ..EmissionParams::default() };
    let error = gpu.bake(&gas, &params).unwrap_err();
    assert!(error.to_string().contains("sweep"), "{error}");
}

#[test]
fn the_thesis_image_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas_params = GasParams { size: 48, ..GasParams::default() };
    let emission_params = EmissionParams::default();
    let gas = nebula::generate(&gas_params, &Silent).unwrap();
    let emission = nebula::bake(&gas, &emission_params, &Silent).unwrap();
    let cameras = [Camera::default(), Camera { eye: Vec3::new(0.2, -0.1, 0.3), ..Camera::default() }];
    for camera in cameras {
        let params = thesis(160, 120);
        let cpu = cast_on_cpu(&RenderVolume::new(&emission).unwrap(), &camera, &params);
        // The CPU's emission volume rendered on the GPU...
        let uploaded = gpu.upload(&emission.0).unwrap();
        let same_volume = gpu.render(&uploaded, &camera, &params).unwrap();
        let psnr = psnr_u8(&to8(&cpu), &to8(&same_volume));
        let worst = largest_pixel_difference(&cpu, &same_volume);
        eprintln!("render from {}: {psnr:.1} dB, largest difference {worst:.2e}", camera.eye);
        // The same volume: only half precision and the hardware's filter weights differ, so this
        // is held tighter than the CPU's own fast caster against its reference (45 dB, 2e-3).
        assert!(psnr >= 50.0, "render from {}: {psnr:.1} dB", camera.eye);
        assert!(worst < 2e-3, "render from {}: largest difference {worst}", camera.eye);
        // ...and the whole pipeline on the GPU.
        let density = gpu.generate(&gas_params).unwrap();
        let baked = gpu.bake(&density, &emission_params).unwrap();
        let all_gpu = gpu.render(&baked, &camera, &params).unwrap();
        let psnr = psnr_u8(&to8(&cpu), &to8(&all_gpu));
        eprintln!("pipeline from {}: {psnr:.1} dB", camera.eye);
        assert!(psnr >= 40.0, "pipeline from {}: {psnr:.1} dB", camera.eye);
    }
}

#[test]
fn render_time_fronts_match_the_cpu() {
    // The default preset's gas, bands, detail and fronts: the density and the depths baked on
    // the GPU, the bands applied per sample by render.wgsl, against the CPU's fast caster.
    let Some(gpu) = gpu() else { return };
    let preset = Preset::Default;
    let gas_params = GasParams { size: 48, seed: 3, ..preset.gas() };
    let mut density = nebula::generate(&gas_params, &Silent).unwrap();
    let star = nebula::bake::placement::auto_star(&density);
    // A clump as dense as a globule (neutral 400 at its centre, falling to 0 at its edge), so
    // that the detail's easing in dense gas (`detail::damped_in_dense_gas`, `damped_detail`) is
    // compared too.
    let n = density.0.size();
    let (clump, radius) = (Vec3::new(0.15, 0.2, 0.45), 0.3);
    for (i, voxel) in density.0.voxels_mut().iter_mut().enumerate() {
        let centre = |k: usize| (k as f32 + 0.5) * 2.0 / n as f32 - 1.0;
        let p = Vec3::new(centre(i % n), centre((i / n) % n), centre(i / (n * n)));
        voxel[3] += 400.0 * (1.0 - p.distance(clump) / radius).max(0.0);
    }
    let emission_params = preset.emission_params().with_star(star);
    let (_, depths) = nebula::bake::bake_keeping_depths(&density, &emission_params, &Silent).unwrap();
    let bands = nebula::bake::Bands::of(&emission_params);
    let volume = RenderVolume::with_fronts(&density, &depths, bands).unwrap();
    let params = RenderParams { width: 160, height: 120, ..preset.render_params() };
    assert!(params.fronts > 0.0 && params.detail > 0.0);
    let camera = Camera { eye: Vec3::new(0.3, 0.8, 2.4), ..Camera::default() };
    let cpu = cast_on_cpu(&volume, &camera, &params);
    let uploaded = gpu.upload(&density.0).unwrap();
    let (_, gpu_depths) = gpu.bake_keeping_depths(&uploaded, &emission_params).unwrap();
    let light = Light::Fronts { density: &uploaded, depths: &gpu_depths, bands };
    let on_gpu = gpu.render(light, &camera, &params).unwrap();
    let tone = preset.tone_params();
    let psnr = psnr_u8(
        &nebula::tonemap::to_rgb8(&cpu, &tone).unwrap(),
        &nebula::tonemap::to_rgb8(&on_gpu, &tone).unwrap(),
    );
    eprintln!(
        "render-time fronts: {psnr:.1} dB, largest difference {:.2e}",
        largest_pixel_difference(&cpu, &on_gpu)
    );
    // Measured 68.8 dB on lavapipe: half-precision depths and the hardware's filter weights.
    assert!(psnr >= 50.0, "{psnr:.1} dB");
    // Fronts differ from the baked light the same gas gives: the parity above is not that of two
    // baked images.
    let baked = gpu.bake(&uploaded, &emission_params).unwrap();
    let baked = gpu.render(&baked, &camera, &params).unwrap();
    let apart = psnr_u8(
        &nebula::tonemap::to_rgb8(&baked, &tone).unwrap(),
        &nebula::tonemap::to_rgb8(&on_gpu, &tone).unwrap(),
    );
    eprintln!("baked against fronts: {apart:.1} dB");
    assert!(apart < psnr, "{apart:.1} dB");
}

/// Largest difference of any channel of any pixel, in linear light.
fn largest_pixel_difference(a: &nebula::Image, b: &nebula::Image) -> f32 {
    assert_eq!((a.width, a.height), (b.width, b.height));
    a.pixels.iter().zip(&b.pixels).flat_map(|(p, q)| (0..4).map(|c| (p[c] - q[c]).abs())).fold(0.0, f32::max)
}

#[test]
fn jittered_fine_steps_match_the_cpu() {
    // The default preset at half the thesis's step (blend factors scaled), jittered starts,
    // render-time detail and the dust's reddening.
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 48, seed: 2, ..GasParams::default() }, &Silent).unwrap();
    let emission = nebula::bake(&gas, &EmissionParams::default(), &Silent).unwrap();
    let default = Preset::default().render_params();
    let params = RenderParams { width: 160, height: 120, step: default.step / 2.0, ..default };
    assert!(params.reddening > 0.0);
    assert!(params.jitter && params.step < Preset::Thesis.render_params().step && params.detail > 0.0);
    let camera = Camera::default();
    let cpu = cast_on_cpu(&RenderVolume::new(&emission).unwrap(), &camera, &params);
    let on_gpu = gpu.render(&gpu.upload(&emission.0).unwrap(), &camera, &params).unwrap();
    let tone = Preset::default().tone_params();
    let psnr = psnr_u8(
        &nebula::tonemap::to_rgb8(&cpu, &tone).unwrap(),
        &nebula::tonemap::to_rgb8(&on_gpu, &tone).unwrap(),
    );
    let worst = largest_pixel_difference(&cpu, &on_gpu);
    eprintln!("jittered render: {psnr:.1} dB, largest difference {worst:.2e}");
    assert!(psnr >= 50.0, "{psnr:.1} dB");
    assert!(worst < 2e-3, "largest difference {worst}");
}

#[test]
fn tone_mapping_on_the_gpu_matches_the_cpu() {
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 48, seed: 2, ..GasParams::default() }, &Silent).unwrap();
    let emission = gpu.upload(&nebula::bake(&gas, &EmissionParams::default(), &Silent).unwrap().0).unwrap();
    let (width, height) = (96, 64);
    let params = RenderParams { width, height, ..Preset::default().render_params() };
    let camera = Camera::default();
    let linear = gpu.render(&emission, &camera, &params).unwrap();
    let target = gpu.display_target(width, height).unwrap();
    // An exposure that takes the brightest pixel to the top of the range, so that every curve is
    // exercised over most of its levels.
    let brightest = linear.pixels.iter().flat_map(|p| p[..3].to_vec()).fold(0.0f32, f32::max);
    assert!(brightest > 0.0, "an empty test image");
    // And the natural palette's true colour, per pixel, before the curve.
    let natural = nebula::params::colour::LineColours::natural();
    let mut coloured = linear.clone();
    nebula::tonemap::true_colour(&mut coloured, &natural);
    let cases = ToneMap::ALL.into_iter().flat_map(|t| [(t, false, None), (t, true, None)]);
    for (tone_map, srgb, colours) in cases.chain([(ToneMap::Asinh, false, Some(&natural))]) {
        let tone = ToneParams { exposure: 1.2 / brightest, tone_map, srgb, dither: false, meter: false };
        gpu.render_to(&emission, &camera, &params, &tone, colours, None, &target).unwrap();
        let shown = read_display(&gpu, &target);
        let source = if colours.is_some() { &coloured } else { &linear };
        let expected = nebula::tonemap::to_rgb8(source, &tone).unwrap();
        let worst = levels_apart(&shown, &expected);
        // Rounding of the last level is the only difference allowed.
        assert!(worst <= 1, "{tone_map:?}, srgb {srgb}: {worst} levels apart");
        let lit = expected.iter().filter(|&&v| v > 8).count();
        let brightest = expected.iter().max().copied().unwrap_or(0);
        assert!(
            lit > expected.len() / 50,
            "{tone_map:?}, srgb {srgb}: a nearly black test image ({lit} lit, brightest {brightest})"
        );
    }
}

#[test]
fn stars_on_the_gpu_match_the_cpu() {
    use nebula::render::stars;
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 32, seed: 6, ..GasParams::default() }, &Silent).unwrap();
    let emission = gpu.upload(&nebula::bake(&gas, &EmissionParams::default(), &Silent).unwrap().0).unwrap();
    let (width, height) = (200, 150);
    let params = RenderParams { width, height, ..Preset::default().render_params() };
    let camera = Camera::default();
    let linear = gpu.render(&emission, &camera, &params).unwrap();
    // The background field of seed 3 and two ionizing stars, dimmed by the gas in front of them:
    // on the CPU through the light read back, on the GPU through its own volume.
    let field = stars::star_field(3);
    let embedded = stars::embedded_stars(3, &[Vec3::ZERO, Vec3::new(0.3, -0.2, 0.1)]);
    let light = nebula::Emission(gpu.download(&emission).unwrap());
    let dimmed: Vec<(stars::EmbeddedStar, f32)> = embedded
        .iter()
        .map(|&s| (s, stars::transmittance(&light, camera.eye, s.position, params.step)))
        .collect();
    assert!(dimmed[0].1 < 0.9, "the centre star should be behind some gas: {}", dimmed[0].1);
    let splats = stars::splats(&field, &dimmed, &camera, (width, height), &[]).unwrap();
    assert!(splats.len() > 100, "{} splats in view", splats.len());
    let mut cpu = linear.clone();
    stars::draw_splats(&mut cpu, &splats, &[]);
    let tone = Preset::default().tone_params();
    let target = gpu.display_target(width, height).unwrap();
    let drawn = nebula_gpu::StarsToDraw { field: &field, embedded: &embedded, spikes: &[] };
    gpu.render_to(&emission, &camera, &params, &tone, None, Some(&drawn), &target).unwrap();
    let shown = read_display(&gpu, &target);
    let expected = nebula::tonemap::to_rgb8(&cpu, &tone).unwrap();
    let plain = nebula::tonemap::to_rgb8(&linear, &tone).unwrap();
    let worst = levels_apart(&shown, &expected);
    assert!(worst <= 1, "{worst} levels apart");
    let starred = expected.iter().zip(&plain).filter(|(a, b)| a > b).count();
    assert!(starred > 200, "the stars changed only {starred} values");
    // In true colour the gas is coloured before the stars are added, which stay their own colour.
    let natural = nebula::params::colour::LineColours::natural();
    let mut cpu = linear.clone();
    nebula::tonemap::true_colour(&mut cpu, &natural);
    stars::draw_splats(&mut cpu, &splats, &[]);
    gpu.render_to(&emission, &camera, &params, &tone, Some(&natural), Some(&drawn), &target).unwrap();
    let worst = levels_apart(&read_display(&gpu, &target), &nebula::tonemap::to_rgb8(&cpu, &tone).unwrap());
    assert!(worst <= 1, "natural palette: {worst} levels apart");
    // Webb's diffraction spikes, drawn alike.
    let lines = stars::spike_lines(nebula::params::Spikes::Jwst);
    let spiked = stars::splats(&field, &dimmed, &camera, (width, height), &lines).unwrap();
    let mut cpu = linear.clone();
    stars::draw_splats(&mut cpu, &spiked, &lines);
    let drawn = nebula_gpu::StarsToDraw { field: &field, embedded: &embedded, spikes: &lines };
    gpu.render_to(&emission, &camera, &params, &tone, None, Some(&drawn), &target).unwrap();
    let expected_spiked = nebula::tonemap::to_rgb8(&cpu, &tone).unwrap();
    let worst = levels_apart(&read_display(&gpu, &target), &expected_spiked);
    assert!(worst <= 1, "spikes: {worst} levels apart");
    let more = expected_spiked.iter().zip(&expected).filter(|(a, b)| a > b).count();
    assert!(more > 100, "the spikes changed only {more} values");
}

/// The most 8-bit levels any channel of the RGBA display differs from the expected RGB by.
fn levels_apart(shown: &[u8], expected: &[u8]) -> u8 {
    shown
        .chunks_exact(4)
        .zip(expected.chunks_exact(3))
        .flat_map(|(s, e)| (0..3).map(move |c| s[c].abs_diff(e[c])))
        .max()
        .unwrap_or(0)
}

/// The display target's RGBA8 pixels, read back through a buffer.
fn read_display(gpu: &Gpu, target: &nebula_gpu::DisplayTarget) -> Vec<u8> {
    let (width, height) = target.size();
    let row = (4 * width).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
    let buffer = gpu.device().create_buffer(&wgpu::BufferDescriptor {
        label: Some("display readback"),
        size: u64::from(row * height),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    });
    let mut encoder = gpu.device().create_command_encoder(&wgpu::CommandEncoderDescriptor::default());
    encoder.copy_texture_to_buffer(
        target.texture().as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(row),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d { width, height, depth_or_array_layers: 1 },
    );
    gpu.queue().submit([encoder.finish()]);
    buffer.map_async(wgpu::MapMode::Read, .., |result| result.expect("display readback maps"));
    gpu.wait().unwrap();
    let data = buffer.get_mapped_range(..).unwrap();
    data.chunks_exact(row as usize).flat_map(|line| line[..4 * width as usize].to_vec()).collect()
}

#[test]
fn the_gpu_is_deterministic() {
    let Some(gpu) = gpu() else { return };
    let params = GasParams { size: 24, seed: 11, ..GasParams::default() };
    let once = || {
        let density = gpu.generate(&params).unwrap();
        let emission = gpu.bake(&density, &EmissionParams::default()).unwrap();
        gpu.render(
            &emission,
            &Camera::default(),
            &RenderParams { width: 64, height: 48, ..RenderParams::default() },
        )
        .unwrap()
    };
    assert_eq!(once(), once());
}

#[test]
fn jobs_beyond_the_devices_limits_are_refused_as_too_large() {
    let Some(gpu) = gpu() else { return };
    let limits = gpu.device().limits();
    let too_large = |result: Result<(), nebula_gpu::GpuError>, what: &str| match result {
        Err(nebula_gpu::GpuError::TooLarge(why)) => assert!(!why.is_empty(), "{what}"),
        other => panic!("{what}: expected TooLarge, got {other:?}"),
    };
    // A display wider than the 2D texture limit.
    let wide = limits.max_texture_dimension_2d + 1;
    too_large(gpu.display_target(wide, 1).map(drop), "a display target");
    // A volume deeper than the 3D texture limit, before anything is generated.
    let deep = limits.max_texture_dimension_3d as usize + 1;
    let gas = GasParams { size: deep, ..GasParams::default() };
    too_large(gpu.generate(&gas).map(drop), "a volume");
    // An image whose pixels exceed one storage binding.
    let emission = gpu.generate(&GasParams { size: 16, ..GasParams::default() }).unwrap();
    let side = nebula::params::MAX_IMAGE_SIDE;
    if u64::from(side) * u64::from(side) * 16 > limits.max_storage_buffer_binding_size {
        let params = RenderParams { width: side, height: side, ..Preset::Default.render_params() };
        too_large(gpu.render(&emission, &Camera::default(), &params).map(drop), "an image");
    }
}

/// A device lost mid-render (destroyed from another thread while the cast runs, as a driver
/// reset or an unplugged GPU would lose it) is an error from `render`, not a panic or a hang;
/// and so is every call after it.
#[test]
fn a_device_lost_mid_render_is_an_error() {
    let Some(gpu) = gpu() else { return };
    let gas = nebula::generate(&GasParams { size: 32, ..GasParams::default() }, &Silent).unwrap();
    let emission = nebula::bake(&gas, &EmissionParams::default(), &Silent).unwrap();
    let uploaded = gpu.upload(&emission.0).unwrap();
    let params = RenderParams { width: 2048, height: 2048, ..Preset::Thesis.render_params() };
    let camera = Camera::default();
    let rendered = std::thread::scope(|scope| {
        let cast = scope.spawn(|| gpu.render(&uploaded, &camera, &params));
        std::thread::sleep(std::time::Duration::from_millis(50));
        gpu.device().destroy();
        cast.join().expect("render does not panic")
    });
    // The cast may have finished before the loss; the next one cannot.
    let after = gpu.render(&uploaded, &camera, &params);
    assert!(rendered.is_err() || after.is_err(), "a destroyed device still renders");
    let error = after.expect_err("a destroyed device renders nothing").to_string();
    assert_eq!(error.lines().count(), 1, "{error}");
}
