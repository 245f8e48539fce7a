//! Criterion bench of the beam assembly at 10³, 10⁴ and 10⁵ elements.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use smartbeam::fem::{assemble, BeamProperties, Layout};

fn bench_assembly(c: &mut Criterion) {
    let props = BeamProperties::paper();
    let mut group = c.benchmark_group("assemble");
    for n in [1_000usize, 10_000, 100_000] {
        let patches: Vec<usize> = (0..n).step_by(10).collect();
        let layout = Layout::cantilever(&props, n, &patches);
        group.bench_with_input(BenchmarkId::from_parameter(n), &layout, |b, layout| {
            b.iter(|| assemble(&props, layout).expect("valid beam"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_assembly);
criterion_main!(benches);
