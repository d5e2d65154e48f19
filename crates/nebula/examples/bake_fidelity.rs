//! How close the fast bake is to `exact`: optical depth, emission volume and the `thesis` image.
//! `cargo run --release -p nebula --example bake_fidelity -- 64 128`
use nebula::sys::compare::{mean_abs_diff, psnr_u8};
use nebula::{BakeMethod, Camera, EmissionParams, GasParams, Preset, Silent};

fn main() {
    let sizes: Vec<usize> = std::env::args().skip(1).map(|s| s.parse().expect("sizes")).collect();
    for size in if sizes.is_empty() { vec![64] } else { sizes } {
        let gas = nebula::generate(&GasParams { size, ..GasParams::default() }, &Silent).unwrap();
        for star in [nebula::Vec3::ZERO, nebula::Vec3::new(0.3, -0.2, 0.1)] {
            let t = std::time::Instant::now();
            let exact_x = nebula::bake::exact::optical_depths_exact(&gas, star).unwrap();
            let t_exact = t.elapsed();
            let t = std::time::Instant::now();
            let sweep_x = nebula::bake::sweep::optical_depths(&gas, star).unwrap();
            let t_sweep = t.elapsed();
            let band: Vec<(f32, f32)> =
                exact_x.iter().zip(&sweep_x).filter(|(e, _)| **e < 0.5).map(|(e, s)| (*e, *s)).collect();
            let mae_band = mean_abs_diff(band.iter().map(|p| p.0), band.iter().map(|p| p.1));
            let render = |method| {
                let params = EmissionParams { method, ..EmissionParams::default().with_star(star) };
                let emission = nebula::bake(&gas, &params, &Silent).unwrap();
                let rp = nebula::RenderParams { ..Preset::Thesis.render_params() };
                let image = nebula::render_reference(
                    nebula::render::Light::Baked(&emission),
                    &Camera::default(),
                    &rp,
                    &Silent,
                )
                .unwrap();
                (emission, nebula::tonemap::to_rgb8(&image, &Preset::Thesis.tone_params()).unwrap())
            };
            let (e_exact, img_exact) = render(BakeMethod::Exact);
            let (e_sweep, img_sweep) = render(BakeMethod::Sweep);
            let flat = |e: &nebula::Emission| e.0.voxels().iter().flatten().copied().collect::<Vec<f32>>();
            let (fe, fs) = (flat(&e_exact), flat(&e_sweep));
            let mean_emission = fe.iter().map(|v| f64::from(*v)).sum::<f64>() / fe.len() as f64;
            println!(
                "size {size} star {star}: depth MAE {:.4} (where x < 0.5: {:.4}, {} voxels), emission MAE {:.5} (mean value {:.4}), thesis image PSNR {:.2} dB; exact {:.2?}, sweep {:.2?}",
                mean_abs_diff(exact_x.iter().copied(), sweep_x.iter().copied()),
                mae_band,
                band.len(),
                mean_abs_diff(fe.iter().copied(), fs.iter().copied()),
                mean_emission,
                psnr_u8(&img_exact, &img_sweep),
                t_exact,
                t_sweep
            );
        }
    }
}
