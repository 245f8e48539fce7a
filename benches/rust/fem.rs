//! Criterion bench of the beam assembly at 10³, 10⁴ and 10⁵ elements.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use smartbeam::fem::{assemble, BeamProperties};

fn paper() -> BeamProperties {
    BeamProperties {
        length: 0.3,
        width: 0.04,
        thickness: 0.0096,
        density: 1600.0,
        youngs_modulus: 1.5e11,
        piezo_d31: 254e-12,
        piezo_g31: 11.5e-3,
        piezo_youngs_modulus: 1.5e11,
        piezo_width: 0.04,
        piezo_thickness: 0.0002,
        piezo_density: 7600.0,
    }
}

fn bench_assembly(c: &mut Criterion) {
    let props = paper();
    let mut group = c.benchmark_group("assemble");
    for n in [1_000usize, 10_000, 100_000] {
        let patches: Vec<usize> = (0..n).step_by(10).collect();
        group.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, &n| {
            b.iter(|| assemble(&props, n, &patches).expect("valid beam"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_assembly);
criterion_main!(benches);
