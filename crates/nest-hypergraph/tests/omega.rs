//! The small-world formation `Ω` and its seeded draws `η`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_hypergraph::{Beta, EtaKey, HypergraphError, Incidence, Omega, Shortcuts};
use proptest::prelude::*;
use rayon::prelude::*;

fn arb_scene() -> impl Strategy<Value = (usize, usize, Vec<f32>, Vec<f32>, Vec<f32>, u64, u64)> {
    (1usize..12, 1usize..8).prop_flat_map(|(n, s)| {
        (
            Just(n),
            Just(s),
            proptest::collection::vec(0.0f32..=1.0, n * s),
            proptest::collection::vec(0.0f32..=1.0, n),
            proptest::collection::vec(0.0f32..=1.0, n),
            any::<u64>(),
            any::<u64>(),
        )
    })
}

proptest! {
    #[test]
    fn never_drops_an_entry_that_reaches_its_threshold(
        (n, s, c, alpha, beta, seed, scene) in arb_scene()
    ) {
        let f = Omega::new(&c, n, s, &alpha, Beta::PerVertex(&beta))
            .shortcuts(Shortcuts::Seeded(EtaKey::new(seed, scene)))
            .form()
            .unwrap();
        let eta = EtaKey::new(seed, scene).draws(n * s);
        for i in 0..n {
            for j in 0..s {
                let definite = c[i * s + j] >= alpha[i];
                let shortcut = !definite && eta[i * s + j] <= beta[i];
                prop_assert_eq!(f.hyperedges.contains(i, j), definite || shortcut);
            }
        }
        let flags: Vec<_> = f.hyperedges.entries()
            .map(|(i, j, _)| c[i * s + j] < alpha[i])
            .collect();
        prop_assert_eq!(&f.is_shortcut, &flags);
    }

    #[test]
    fn the_same_seed_reproduces_and_another_scene_differs(
        (n, s, c, alpha, _beta, seed, scene) in arb_scene()
    ) {
        let form = |key| Omega::new(&c, n, s, &alpha, Beta::Shared(0.5))
            .shortcuts(Shortcuts::Seeded(key))
            .form()
            .unwrap();
        prop_assert_eq!(form(EtaKey::new(seed, scene)), form(EtaKey::new(seed, scene)));
        prop_assert_ne!(
            EtaKey::new(seed, scene).draws(64),
            EtaKey::new(seed, scene.wrapping_add(1)).draws(64)
        );
    }

    #[test]
    fn beta_zero_is_the_thresholded_set_and_beta_one_is_full(
        (n, s, c, alpha, _beta, seed, scene) in arb_scene()
    ) {
        let key = Shortcuts::Seeded(EtaKey::new(seed, scene));
        let zero = Omega::new(&c, n, s, &alpha, Beta::Shared(0.0)).shortcuts(key).form().unwrap();
        let thresholded = Incidence::try_from_scores(n, s, &c, &alpha).unwrap();
        prop_assert_eq!(&zero.hyperedges, &thresholded);
        prop_assert_eq!(zero.n_shortcuts(), 0);
        let off = Omega::new(&c, n, s, &alpha, Beta::Shared(0.7)).form().unwrap();
        prop_assert_eq!(&off.hyperedges, &thresholded);
        let one = Omega::new(&c, n, s, &alpha, Beta::Shared(1.0)).shortcuts(key).form().unwrap();
        prop_assert_eq!(one.hyperedges.nnz(), n * s);
    }
}

#[test]
fn padded_vertices_never_join() {
    let c = [1.0, 1.0, 1.0, 1.0, 0.0, 0.0];
    let alpha = [0.5; 3];
    let valid = [true, false, true];
    let f = Omega::new(&c, 3, 2, &alpha, Beta::Shared(1.0))
        .shortcuts(Shortcuts::Seeded(EtaKey::new(1, 2)))
        .valid(&valid)
        .form()
        .unwrap();
    assert_eq!(f.hyperedges.vertex_degrees(), vec![2, 0, 2]);
    assert_eq!(f.is_shortcut, vec![false, false, true, true]);
}

#[test]
fn given_draws_are_used_as_is() {
    let c = [0.1, 0.9, 0.1, 0.1];
    let alpha = [0.5, 0.5];
    let eta = [0.2, 1.0, 0.6, 0.4];
    let f = Omega::new(&c, 2, 2, &alpha, Beta::PerVertex(&[0.3, 0.5]))
        .shortcuts(Shortcuts::Given(&eta))
        .form()
        .unwrap();
    // (0,0): 0.2 <= 0.3 shortcut; (0,1) definite; (1,0): 0.6 > 0.5 no; (1,1): 0.4 <= 0.5 shortcut.
    assert_eq!(f.hyperedges.to_dense(), vec![1.0, 1.0, 0.0, 1.0]);
    assert_eq!(f.is_shortcut, vec![true, false, true]);
}

#[test]
fn bad_inputs_are_errors() {
    let c = [0.5; 4];
    let alpha = [0.5; 2];
    assert!(matches!(
        Omega::new(&c, 2, 2, &alpha, Beta::Shared(1.5)).form(),
        Err(HypergraphError::ProbabilityOutOfRange { what: "beta", .. })
    ));
    assert!(matches!(
        Omega::new(&c, 2, 2, &alpha, Beta::PerVertex(&[0.1])).form(),
        Err(HypergraphError::LengthMismatch {
            what: "beta [n]",
            ..
        })
    ));
    assert!(matches!(
        Omega::new(&c, 2, 3, &alpha, Beta::Shared(0.1)).form(),
        Err(HypergraphError::LengthMismatch {
            what: "scores C [n, s]",
            ..
        })
    ));
    assert!(matches!(
        Omega::new(&[0.5, f32::NAN, 0.5, 0.5], 2, 2, &alpha, Beta::Shared(0.1)).form(),
        Err(HypergraphError::NonFinite {
            what: "score",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Omega::new(&c, 2, 2, &alpha, Beta::Shared(0.1))
            .shortcuts(Shortcuts::Given(&[0.5, -0.1, 0.5, 0.5]))
            .form(),
        Err(HypergraphError::ProbabilityOutOfRange {
            what: "eta",
            index: 1,
            ..
        })
    ));
    assert!(
        Omega::new(&c, 2, 2, &alpha, Beta::Shared(0.1))
            .valid(&[true])
            .form()
            .is_err()
    );
}

#[test]
fn shortcut_rate_matches_beta() {
    // With every score below threshold, the shortcut fraction is Binomial(n s, beta) / n s.
    let (n, s, beta) = (400, 50, 0.3);
    let c = vec![0.0; n * s];
    let alpha = vec![0.5; n];
    let f = Omega::new(&c, n, s, &alpha, Beta::Shared(beta))
        .shortcuts(Shortcuts::Seeded(EtaKey::new(3, 9)))
        .form()
        .unwrap();
    let rate = f.n_shortcuts() as f64 / (n * s) as f64;
    let sd = (beta as f64 * (1.0 - beta as f64) / (n * s) as f64).sqrt();
    assert!((rate - beta as f64).abs() < 5.0 * sd, "rate {rate}");
}

#[test]
fn eta_is_uniform_on_the_half_open_unit_interval() {
    let draws = EtaKey::new(42, 0).draws(200_000);
    assert!(draws.iter().all(|&e| e > 0.0 && e <= 1.0));
    let mean = draws.iter().map(|&e| f64::from(e)).sum::<f64>() / draws.len() as f64;
    let var = draws
        .iter()
        .map(|&e| (f64::from(e) - mean).powi(2))
        .sum::<f64>()
        / draws.len() as f64;
    assert!((mean - 0.5).abs() < 0.003, "mean {mean}");
    assert!((var - 1.0 / 12.0).abs() < 0.002, "variance {var}");
    // Chi-square over 20 equal bins: 19 degrees of freedom, the 99.9% quantile is 43.8.
    let mut bins = [0usize; 20];
    for &e in &draws {
        bins[((e * 20.0).ceil() as usize).clamp(1, 20) - 1] += 1;
    }
    let expected = draws.len() as f64 / 20.0;
    let chi2: f64 = bins
        .iter()
        .map(|&b| (b as f64 - expected).powi(2) / expected)
        .sum();
    assert!(chi2 < 43.8, "chi-square {chi2}");
}

#[test]
fn eta_does_not_depend_on_access_order_or_threads() {
    let key = EtaKey::new(7, 1234);
    let sequential = key.draws(5000);
    let random_access: Vec<f32> = (0..5000u64).into_par_iter().map(|i| key.eta(i)).collect();
    assert_eq!(sequential, random_access);
    let mut tail = vec![0.0; 100];
    key.fill(4900, &mut tail);
    assert_eq!(&sequential[4900..], &tail[..]);
    // Scenes formed in parallel equal scenes formed one after another.
    let c: Vec<f32> = (0..60).map(|k| (k % 7) as f32 / 7.0).collect();
    let alpha = [0.6; 12];
    let form = |scene: u64| {
        Omega::new(&c, 12, 5, &alpha, Beta::Shared(0.2))
            .shortcuts(Shortcuts::Seeded(EtaKey::new(99, scene)))
            .form()
            .unwrap()
    };
    let seq: Vec<_> = (0..64).map(form).collect();
    let par: Vec<_> = (0..64).into_par_iter().map(form).collect();
    assert_eq!(seq, par);
}

#[test]
fn named_scenes_hash_with_fnv1a() {
    // Published FNV-1a 64 test vectors: "" -> cbf29ce484222325, "a" -> af63dc4c8601ec8c,
    // "foobar" -> 85944171f73967e8.
    assert_eq!(EtaKey::from_name(0, "").stream, 0xcbf2_9ce4_8422_2325);
    assert_eq!(EtaKey::from_name(0, "a").stream, 0xaf63_dc4c_8601_ec8c);
    assert_eq!(EtaKey::from_name(0, "foobar").stream, 0x8594_4171_f739_67e8);
}
