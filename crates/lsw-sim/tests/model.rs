//! Properties of the model's building blocks.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use lsw_sim::arm::{self_reflector, Pose};
use lsw_sim::catalogue::{angle_factor, position_factor, ANGLE_FACTORS, POSITION_FACTORS};
use lsw_sim::synth::link_response;
use lsw_sim::track::{human_peak_rate, Profile};
use lsw_sim::SimConfig;
use proptest::prelude::*;

#[test]
fn the_links_pass_region_is_18_to_19_khz() {
    let cfg = SimConfig::default();
    assert!((link_response(&cfg, 19_000.0).norm() - 1.0).abs() < 1e-12);
    let (mut best, mut at) = (0.0, 0.0);
    let mut f = 500.0;
    while f < 47_500.0 {
        let g = link_response(&cfg, f).norm();
        if g > best {
            best = g;
            at = f;
        }
        f += 10.0;
    }
    assert!((18_000.0..=19_000.0).contains(&at), "peak at {at} Hz");
}

#[test]
fn tables_are_reproduced_at_their_points() {
    for (a, f) in ANGLE_FACTORS {
        assert!((angle_factor(a) - f).abs() < 1e-12);
    }
    for (p, f) in POSITION_FACTORS {
        assert!((position_factor(p) - f).abs() < 1e-12);
    }
    let min = ANGLE_FACTORS.iter().map(|x| x.1).fold(f64::MAX, f64::min);
    assert_eq!(min, angle_factor(120.0));
    let peak = human_peak_rate();
    let max = (0..=1000)
        .map(|i| Profile::HumanApproach.rate(f64::from(i) / 1000.0))
        .fold(0.0, f64::max);
    assert!((peak - max).abs() < 1e-4);
}

proptest! {
    #[test]
    fn profiles_run_from_0_to_1_monotonically_with_their_rate(u in 0.0f64..1.0, du in 1e-4f64..1e-3) {
        for p in [Profile::Linear, Profile::HumanApproach, Profile::MinimumJerk] {
            prop_assert!(p.progress(0.0).abs() < 1e-12);
            prop_assert!((p.progress(1.0) - 1.0).abs() < 1e-12);
            let u1 = (u + du).min(1.0);
            prop_assert!(p.progress(u1) >= p.progress(u) - 1e-15);
            let numeric = (p.progress(u1) - p.progress(u)) / (u1 - u);
            let mid = p.rate(0.5 * (u + u1));
            prop_assert!((numeric - mid).abs() < 1e-3 * (1.0 + mid.abs()));
        }
    }

    #[test]
    fn angle_factor_is_periodic_and_bounded(a in -720.0f64..720.0) {
        let f = angle_factor(a);
        prop_assert!((f - angle_factor(a + 360.0)).abs() < 1e-9);
        prop_assert!((0.4..=1.0).contains(&f));
    }

    #[test]
    fn decay_falls_from_one_at_contact(d in 0.0f64..2.0, dd in 1e-4f64..0.1) {
        let s = SimConfig::default().standing_wave;
        prop_assert!((s.decay(0.0) - 1.0).abs() < 1e-15);
        prop_assert!(s.decay(d + dd) < s.decay(d));
        // Far out it falls as 1/d^2 (spreading of the leaked wave and its echo).
        let far = s.decay(100.0) / s.decay(200.0);
        prop_assert!((far - 4.0).abs() < 0.01);
    }

    #[test]
    fn own_links_never_come_closer_than_the_joint_limits_allow(q in proptest::array::uniform7(-3.2f64..5.3)) {
        let cfg = SimConfig::default();
        let pose: Pose = q;
        let r = self_reflector(&cfg.link, &pose);
        prop_assert!(r.distance_m >= cfg.link.min_self_clearance_m);
        prop_assert!(r.distance_m.is_finite());
        prop_assert!((0.0..360.0).contains(&r.angle_deg));
    }
}
