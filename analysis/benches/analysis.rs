//! Speed of the analysis: one eq. (2) branch fit of 200 samples (the paper's single start, the
//! default, and the multi-start option), and a 20-cycle trial analysed end to end (parse `samples.csv` text,
//! smooth, split, fit 40 branches, figures, report), on one core and, as `tbm analyze` runs it,
//! with the branches fitted on every core.
//!
//! `cargo bench -p analysis --bench analysis`

use analysis::{
    characteristic::{AnalysisOptions, analyze},
    eq2::Eq2Params,
    fit::{FitOptions, Starts, fit_branch_with},
    report::{TrialInput, build},
    synthetic::{Noise, bench_trial_csv, branch},
    trial::read_samples,
};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

const FLEX: Eq2Params = analysis::synthetic::EXAMPLE_FLEXION;

fn benches(c: &mut Criterion) {
    // The same branch as the Octave cross-check's timing branch (analysis/tests/octave_crosscheck.rs).
    let (phi, m) = branch(&FLEX, -35.0, 5.0, 200, 0.1, &mut Noise::new(20_240_611));
    let mut g = c.benchmark_group("fit_branch_200");
    for (name, starts) in [
        ("paper_start", Starts::Paper),
        ("multi_start", Starts::PaperAndGrid),
    ] {
        let options = FitOptions { starts };
        g.bench_function(name, |b| {
            b.iter(|| fit_branch_with(black_box(&phi), black_box(&m), &options))
        });
    }
    g.finish();

    let text = bench_trial_csv();
    let mut g = c.benchmark_group("trial_20_cycles");
    g.sample_size(10);
    let cores = std::thread::available_parallelism().unwrap_or(std::num::NonZeroUsize::MIN);
    for (name, threads) in [
        ("end_to_end", std::num::NonZeroUsize::MIN),
        ("end_to_end_all_cores", cores),
    ] {
        let options = AnalysisOptions {
            threads,
            ..AnalysisOptions::default()
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let s = read_samples(black_box(text.as_bytes())).unwrap();
                let a = analyze(&s, &options);
                let input = TrialInput {
                    name: "bench",
                    subject: "s01",
                    note: "",
                    samples: &s,
                    analysis: &a,
                };
                build(&[input], &[])
            })
        });
    }
    g.finish();
}

criterion_group!(analysis, benches);
criterion_main!(analysis);
