//! Batched boundary refinement against the reference alone: the ensemble
//! only narrows the brackets, so the located boundary must be the
//! reference's, within the tolerance, even when the ensemble puts the
//! change in the wrong place.

use slidemap::core::model::{Backlash, Params};
use slidemap::core::observe::{Horizon, Observables};
use slidemap::ensemble::cpu::CpuBackend;
use slidemap::ensemble::{Backend, Job, Precision};
use slidemap::reference::Method;
use slidemap::study::boundary::{refine_batched, Bracket, Refiner};

fn horizon() -> Horizon {
    Horizon::from_times(60.0, 30.0, Params::default().period())
}

fn refiner() -> Refiner {
    Refiner {
        base: Params::default(),
        backlash: Backlash::Cubic,
        x0: [0.0; 3],
        horizon: horizon(),
        rtol: 1e-10,
        method: Method::Taylor,
        tol: 1e-6,
    }
}

/// The CPU backend on a batch, as `boundary` runs its rounds.
fn ensemble(instances: &[Params]) -> slidemap::Result<Vec<Observables>> {
    let job = Job::new(instances.to_vec(), Backlash::Cubic, horizon(), 64)?;
    Ok(CpuBackend {
        precision: Precision::F32,
    }
    .run(&job, &|_| {})?)
}

#[test]
fn batched_rounds_find_the_references_boundary() {
    // Where stick vanishes along f0 at fs = 1.5 (the paper's Fig. 12).
    let (lo, hi) = (4.4, 4.7);
    let alone = refiner().refine("f0", lo, hi).unwrap().expect("a boundary");
    let found = refine_batched(
        vec![Bracket::new("f0", Params::default(), lo, hi)],
        &ensemble,
        &|_| refiner(),
        &|_| {},
    )
    .unwrap();
    let batched = found[0].as_ref().expect("confirmed");
    assert_eq!(
        (batched.regime_lo, batched.regime_hi),
        (alone.regime_lo, alone.regime_hi)
    );
    assert!(
        (batched.value - alone.value).abs() <= 1e-6,
        "batched {} vs reference alone {}",
        batched.value,
        alone.value
    );
    assert!(batched.hi - batched.lo <= 1e-6);
    // The ensemble narrowed the bracket: the reference ran a handful of
    // times, not the ~20 of a bisection from the grid's bracket.
    assert!(
        batched.reference_runs < alone.reference_runs,
        "{} vs {}",
        batched.reference_runs,
        alone.reference_runs
    );
}

#[test]
fn a_misplaced_ensemble_boundary_is_walked_back_to_the_references() {
    let (lo, hi) = (4.4, 4.7);
    let alone = refiner().refine("f0", lo, hi).unwrap().expect("a boundary");
    // An ensemble that sees the change 0.01 above or below where it is:
    // real observables from either side, chosen by a shifted threshold.
    let sides = ensemble(&[
        Params {
            f0: lo,
            ..Params::default()
        },
        Params {
            f0: hi,
            ..Params::default()
        },
    ])
    .unwrap();
    assert_ne!(sides[0].regime, sides[1].regime);
    for shift in [alone.value + 0.01, alone.value - 0.01] {
        let liar = |instances: &[Params]| -> slidemap::Result<Vec<Observables>> {
            Ok(instances
                .iter()
                .map(|p| sides[(p.f0 >= shift) as usize])
                .collect())
        };
        let found = refine_batched(
            vec![Bracket::new("f0", Params::default(), lo, hi)],
            &liar,
            &|_| refiner(),
            &|_| {},
        )
        .unwrap();
        let b = found[0].as_ref().expect("confirmed after walking");
        assert!(
            (b.value - alone.value).abs() <= 1e-6,
            "ensemble at {shift}: {} vs {}",
            b.value,
            alone.value
        );
    }
}
