use nebula::render::fast::{Canvas, RenderVolume, render_into};
use nebula::sys::simd;
use nebula::*;
use std::time::Instant;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let size: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(256);
    let rounds: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(20);
    // variants: "BAND=32,PF=1;BAND=16,PF=1"
    let variants: Vec<Vec<(String, String)>> = args
        .get(3)
        .map(|s| {
            s.split(';')
                .map(|v| {
                    v.split(',')
                        .filter(|kv| !kv.is_empty())
                        .map(|kv| {
                            let (k, x) = kv.split_once('=').unwrap();
                            (k.to_string(), x.to_string())
                        })
                        .collect()
                })
                .collect()
        })
        .unwrap_or(vec![vec![]]);
    let gas = generate(&GasParams { size, ..Preset::Thesis.gas() }, &Silent).unwrap();
    let emission = bake(&gas, &Preset::Thesis.emission_params(), &Silent).unwrap();
    drop(gas);
    let volume = RenderVolume::new(&emission).unwrap();
    println!("empty blocks {:.3}", volume.empty_fraction());
    let w: u32 = std::env::var("W").ok().and_then(|s| s.parse().ok()).unwrap_or(1024);
    let params =
        RenderParams { width: w, height: 768, caster: Caster::Slices, ..Preset::Thesis.render_params() };
    let mut canvases: Vec<Canvas> =
        variants
            .iter()
            .map(|v| {
                if v.iter().any(|(k, _)| k == "MANY") { Canvas::for_many_frames() } else { Canvas::default() }
            })
            .collect();
    let mut cam = Camera::default();
    if let Ok(e) = std::env::var("EYE") {
        let v: Vec<f32> = e.split(',').map(|x| x.parse().unwrap()).collect();
        cam.eye = glam::Vec3::new(v[0], v[1], v[2]);
    }
    let mut times = vec![vec![]; variants.len()];
    let mut samples = vec![0; variants.len()];
    let mut images: Vec<Vec<u8>> = vec![vec![]; variants.len()];
    for round in 0..rounds + 1 {
        for (v, kvs) in variants.iter().enumerate() {
            for (k, x) in kvs {
                unsafe { std::env::set_var(k, x) };
            }
            let t = Instant::now();
            samples[v] =
                render_into(&volume, &cam, &params, simd::active(), &Silent, &mut canvases[v]).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            if round > 0 {
                times[v].push(ms);
            }
            for (k, _) in kvs {
                unsafe { std::env::remove_var(k) };
            }
            if round == 0 {
                images[v] =
                    canvases[v].image.pixels.iter().flat_map(|p| p.map(|c| c.to_bits() as u8)).collect();
            }
        }
    }
    for (v, t) in times.iter_mut().enumerate() {
        t.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let same = images[v] == images[0];
        println!(
            "{:?}: samples {} best {:.1} q1 {:.1} median {:.1} ms  same-as-first {}",
            variants[v],
            samples[v],
            t[0],
            t[t.len() / 4],
            t[t.len() / 2],
            same
        );
    }
}
