//! Benchmarks by pipeline stage, with peers measured in the same run.
//!
//! `cargo bench -p nebula --bench stages` (all groups) or `... -- generate` (one group).
//! Throughput is reported per second; BENCHMARKS.md divides by the thread count where a figure
//! is per thread.

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nebula::gas::noise::octave_count;
use nebula::render::fast::RenderVolume;
use nebula::{BakeMethod, Camera, EmissionParams, GasParams, Preset, Silent};

fn one_thread<T: Send>(work: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("a pool").install(work)
}

fn generate(c: &mut Criterion) {
    let params = GasParams::default();
    let n = params.size;
    let octaves = octave_count(n, params.base_frequency);
    let mut group = c.benchmark_group("generate");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));

    group.throughput(Throughput::Elements((n * n * n * 4 * octaves) as u64));
    group.bench_function(format!("nebula {n}^3 x 4 channels, {octaves} octaves, all threads"), |b| {
        b.iter(|| nebula::generate(black_box(&params), &Silent).unwrap())
    });
    group.bench_function(format!("nebula {n}^3 x 4 channels, {octaves} octaves, 1 thread"), |b| {
        b.iter(|| one_thread(|| nebula::generate(black_box(&params), &Silent).unwrap()))
    });

    // simdnoise: one fbm_3d grid of the same size and octave count, single-threaded.
    group.throughput(Throughput::Elements((n * n * n * octaves) as u64));
    group.bench_function(format!("simdnoise fbm_3d {n}^3, {octaves} octaves, 1 thread"), |b| {
        b.iter(|| {
            simdnoise::NoiseBuilder::fbm_3d(n, n, n)
                .with_freq(params.base_frequency / n as f32)
                .with_octaves(octaves as u8)
                .with_seed(1)
                .generate()
        })
    });

    // noise: Fbm<Perlin>, point by point; a smaller grid, the rate is what counts.
    let m = 64;
    group.throughput(Throughput::Elements((m * m * m * octaves) as u64));
    group.bench_function(format!("noise Fbm<Perlin> {m}^3, {octaves} octaves, 1 thread"), |b| {
        use noise::{Fbm, MultiFractal, NoiseFn, Perlin};
        let fbm = Fbm::<Perlin>::new(1).set_octaves(octaves).set_frequency(f64::from(params.base_frequency));
        b.iter(|| {
            let mut sum = 0.0;
            for z in 0..m {
                for y in 0..m {
                    for x in 0..m {
                        let p = [x, y, z].map(|i| (i as f64 + 0.5) / m as f64);
                        sum += fbm.get(p);
                    }
                }
            }
            sum
        })
    });
    group.finish();
}

fn bake(c: &mut Criterion) {
    let mut group = c.benchmark_group("bake");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));
    for size in [256, 64] {
        let gas = nebula::generate(&GasParams { size, ..GasParams::default() }, &Silent).unwrap();
        group.throughput(Throughput::Elements((size * size * size) as u64));
        for method in
            if size == 256 { vec![BakeMethod::Sweep] } else { vec![BakeMethod::Sweep, BakeMethod::Exact] }
        {
            let params = EmissionParams { method, ..EmissionParams::default() };
            group.bench_function(format!("{} {size}^3", method.name()), |b| {
                b.iter(|| nebula::bake(black_box(&gas), &params, &Silent).unwrap())
            });
        }
        // The physical model to equilibrium, one O7 V star in 100 cm^-3 in a 16 pc cube (the
        // defaults), against the thesis's sweep above on the same gas.
        let physical = EmissionParams { model: nebula::Model::Physical, ..EmissionParams::default() };
        group.bench_function(format!("physical {size}^3"), |b| {
            b.iter(|| nebula::bake(black_box(&gas), &physical, &Silent).unwrap())
        });
    }
    group.finish();
}

fn render(c: &mut Criterion) {
    let gas = nebula::generate(&GasParams::default(), &Silent).unwrap();
    let emission = nebula::bake(&gas, &EmissionParams::default(), &Silent).unwrap();
    drop(gas);
    let volume = RenderVolume::new(&emission).unwrap();
    let params = Preset::Thesis.render_params();
    let camera = Camera::default();
    let mut group = c.benchmark_group("render");
    group.sample_size(10).warm_up_time(Duration::from_secs(1));
    group.throughput(Throughput::Elements(u64::from(params.width * params.height)));
    group.bench_function("fast, thesis, 1024x768, 256^3", |b| {
        b.iter(|| {
            // A fresh canvas each frame, as a still's.
            let mut canvas = nebula::render::fast::Canvas::default();
            nebula::render::fast::cast(&volume, black_box(&camera), &params, &mut canvas, &Silent).unwrap();
            canvas
        })
    });
    group.bench_function("reference, thesis, 1024x768, 256^3", |b| {
        b.iter(|| {
            nebula::render_reference(
                nebula::render::Light::Baked(&emission),
                black_box(&camera),
                &params,
                &Silent,
            )
            .unwrap()
        })
    });
    group.bench_function("prepare (quantise, empty blocks), 256^3", |b| {
        b.iter(|| RenderVolume::new(black_box(&emission)).unwrap())
    });
    group.finish();
}

criterion_group!(benches, generate, bake, render);
criterion_main!(benches);
