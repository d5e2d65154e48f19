//! The fast bake against the reference, as the user sees it: the `thesis` image of a sweep-baked
//! volume must stay within 35 dB PSNR of the image of the exact bake (issue 3's bar), for a star
//! inside the cloud and one off-centre.

use nebula::render::fast::RenderVolume;
use nebula::sys::compare::psnr_u8;
use nebula::{BakeMethod, Camera, EmissionParams, GasParams, Preset, RenderParams, Silent, Vec3};

#[test]
fn the_sweep_keeps_the_thesis_image_within_35_db_of_exact() {
    let gas = nebula::generate(&GasParams { size: 48, ..GasParams::default() }, &Silent).unwrap();
    let params = RenderParams { width: 256, height: 192, ..Preset::Thesis.render_params() };
    let tone = Preset::Thesis.tone_params();
    for star in [Vec3::ZERO, Vec3::new(0.3, -0.2, 0.1)] {
        let image = |method| {
            let emission = nebula::bake(
                &gas,
                &EmissionParams { method, ..EmissionParams::default().with_star(star) },
                &Silent,
            );
            let volume = RenderVolume::new(&emission.unwrap()).unwrap();
            let image = nebula::render::fast::cast(
                &volume,
                &Camera::default(),
                &params,
                &mut nebula::render::fast::Canvas::default(),
                &Silent,
            )
            .unwrap()
            .clone();
            nebula::tonemap::to_rgb8(&image, &tone).unwrap()
        };
        let (exact, sweep) = (image(BakeMethod::Exact), image(BakeMethod::Sweep));
        assert!(exact.iter().filter(|&&v| v > 16).count() > exact.len() / 20, "a nearly black test image");
        let psnr = psnr_u8(&exact, &sweep);
        eprintln!("star {star}: sweep against exact {psnr:.1} dB");
        assert!(psnr >= 35.0, "star {star}: {psnr:.1} dB");
    }
}
