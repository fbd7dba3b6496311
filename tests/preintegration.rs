//! H9: pre-integrated transfer functions (Engel, Kraus, Ertl 2001) against the f64
//! quadrature oracle `segment_reference`.

use gigavoxels::reference::transfer::{PreIntegratedTable, TfError, TfPoint, TransferFunction, segment_reference};

/// Fixed-seed splitmix64.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn p(s: f32, rgb: [f32; 3], sigma: f32) -> TfPoint {
    TfPoint { s, rgb, sigma }
}

/// Smooth ramp: σ 0 → 20, colour varying in all channels.
fn ramp() -> TransferFunction {
    TransferFunction::new(vec![p(0.0, [0.0, 0.2, 1.0], 0.0), p(0.5, [0.8, 0.5, 0.3], 8.0), p(1.0, [1.0, 1.0, 0.0], 20.0)]).unwrap()
}

/// Step: σ jumps 0 → 20 between s = 0.5 and 0.5 + 1e-6 (the nearest representable true
/// step, since control points must have strictly increasing s); colour jumps too.
fn step() -> TransferFunction {
    TransferFunction::new(vec![p(0.0, [0.1, 0.1, 0.1], 0.0), p(0.5, [0.1, 0.1, 0.1], 0.0), p(0.5 + 1e-6, [1.0, 0.5, 0.0], 20.0), p(1.0, [0.0, 0.5, 1.0], 20.0)])
        .unwrap()
}

/// One-bin spike (bin width 1/256): σ = 0 except a tent of height 20 on [0.5, 0.5 + 1/256].
fn spike() -> TransferFunction {
    TransferFunction::new(vec![
        p(0.0, [0.0, 0.0, 0.0], 0.0),
        p(0.5, [0.0, 0.0, 1.0], 0.0),
        p(0.5 + 0.5 / 256.0, [1.0, 1.0, 1.0], 20.0),
        p(0.5 + 1.0 / 256.0, [1.0, 0.0, 0.0], 0.0),
        p(1.0, [0.0, 0.0, 0.0], 0.0),
    ])
    .unwrap()
}

fn tfs() -> Vec<(&'static str, TransferFunction)> {
    vec![("ramp", ramp()), ("step", step()), ("spike", spike())]
}

/// Random segment: mostly uniform s, plus exact diagonals, 1e-7 differences, and s near the
/// features at 0.5 (so steps and spikes are actually crossed or landed in).
fn random_segment(rng: &mut SplitMix) -> (f32, f32, f32) {
    let kind = rng.next_u64() % 10;
    let near = |rng: &mut SplitMix| (0.5 + (rng.unit() - 0.3) * 0.02) as f32;
    let s_f = if kind < 3 { near(rng) } else { rng.unit() as f32 };
    let s_b = match kind {
        0 | 3 => s_f,
        1 | 4 => s_f + if rng.unit() < 0.5 { 1e-7 } else { -1e-7 },
        2 => near(rng),
        _ => rng.unit() as f32,
    };
    let d = if rng.next_u64().is_multiple_of(50) { 0.0 } else { (rng.unit() * 4.0) as f32 };
    (s_f, s_b, d)
}

#[test]
fn random_segments_match_reference() {
    // Tolerance: |α − α_ref| ≤ 1e-3 and each colour channel ≤ 1e-3 per segment.
    const TOL: f64 = 1e-3;
    for (name, tf) in tfs() {
        let table = PreIntegratedTable::build(&tf, 256);
        assert_eq!(table.resolution(), 256);
        let mut rng = SplitMix(0x5EED_0009);
        let (mut worst_a, mut worst_c) = (0.0f64, 0.0f64);
        for i in 0..20_000 {
            let (s_f, s_b, d) = random_segment(&mut rng);
            let (c, a) = table.segment(s_f, s_b, d);
            let (c_ref, a_ref) = segment_reference(&tf, s_f as f64, s_b as f64, d as f64);
            let ea = (a as f64 - a_ref).abs();
            worst_a = worst_a.max(ea);
            assert!(ea <= TOL, "{name} #{i}: alpha {a} vs {a_ref} (s_f={s_f}, s_b={s_b}, d={d})");
            for ch in 0..3 {
                let ec = (c[ch] as f64 - c_ref[ch]).abs();
                worst_c = worst_c.max(ec);
                assert!(ec <= TOL, "{name} #{i}: rgb[{ch}] {} vs {} (s_f={s_f}, s_b={s_b}, d={d})", c[ch], c_ref[ch]);
            }
        }
        println!("{name}: worst |dα| = {worst_a:.3e}, worst |dC| = {worst_c:.3e}");
    }
}

#[test]
fn resolution_does_not_change_the_result() {
    // Tolerance: 1e-6 between resolutions 1 and 256 (the bins only accelerate the lookup).
    let tf = spike();
    let coarse = PreIntegratedTable::build(&tf, 1);
    let fine = PreIntegratedTable::build(&tf, 256);
    let mut rng = SplitMix(7);
    for _ in 0..2000 {
        let (s_f, s_b, d) = random_segment(&mut rng);
        let (c1, a1) = coarse.segment(s_f, s_b, d);
        let (c2, a2) = fine.segment(s_f, s_b, d);
        assert!((a1 - a2).abs() <= 1e-6);
        for ch in 0..3 {
            assert!((c1[ch] - c2[ch]).abs() <= 1e-6);
        }
    }
}

#[test]
fn chain_of_100_segments_matches_reference_chain() {
    // Tolerance: final composited colour (each channel) and alpha within 1/255.
    const TOL: f64 = 1.0 / 255.0;
    for (name, tf) in tfs() {
        let table = PreIntegratedTable::build(&tf, 256);
        let mut rng = SplitMix(0xC4A1_4000);
        let (mut worst_all, mut alphas) = (0.0f64, Vec::new());
        for chain in 0..20 {
            // A wavy path in s that crosses the features around 0.5 repeatedly.
            let phase = rng.unit() * 6.0;
            let amp = 0.05 + 0.45 * rng.unit();
            let s_at = |k: usize| (0.5 + amp * (phase + 0.21 * k as f64).sin()) as f32;
            let (mut c_acc, mut t) = ([0.0f64; 3], 1.0f64);
            let (mut c_ref_acc, mut t_ref) = ([0.0f64; 3], 1.0f64);
            let mut worst = 0.0f64;
            for k in 0..100 {
                let (s_f, s_b) = (s_at(k), s_at(k + 1));
                let d = (rng.unit() * 0.01) as f32;
                let (c, a) = table.segment(s_f, s_b, d);
                let (c_ref, a_ref) = segment_reference(&tf, s_f as f64, s_b as f64, d as f64);
                for ch in 0..3 {
                    c_acc[ch] += t * c[ch] as f64;
                    c_ref_acc[ch] += t_ref * c_ref[ch];
                }
                t *= 1.0 - a as f64;
                t_ref *= 1.0 - a_ref;
            }
            worst = worst.max(((1.0 - t) - (1.0 - t_ref)).abs());
            for ch in 0..3 {
                worst = worst.max((c_acc[ch] - c_ref_acc[ch]).abs());
            }
            assert!(worst <= TOL, "{name} chain {chain}: worst error {worst} (alpha {} vs {})", 1.0 - t, 1.0 - t_ref);
            worst_all = worst_all.max(worst);
            alphas.push(1.0 - t);
        }
        let (lo, hi) = alphas.iter().fold((1.0f64, 0.0f64), |(l, h), &a| (l.min(a), h.max(a)));
        println!("{name} chains: alpha in [{lo:.3}, {hi:.3}], worst error {worst_all:.3e}");
    }
}

#[test]
fn never_nan_on_degenerate_inputs() {
    // Exact checks: d = 0 gives exactly zero; σ = 0 gives exactly zero; everything finite,
    // 0 ≤ α ≤ 1 and 0 ≤ C ≤ α (+1e-6, colours are ≤ 1).
    let ss = [-1.0f32, -1e-3, 0.0, 0.25, 0.5, 0.5 + 5e-7, 0.5 + 1e-6, 0.502, 1.0, 1.5, f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
    let ds = [0.0f32, -1.0, 1e-30, 1e-3, 1.0, 4.0, 1e6, f32::MAX, f32::INFINITY, f32::NAN];
    let mut all = tfs();
    all.push(("default_scan", TransferFunction::default_scan()));
    let huge = TransferFunction::new(vec![p(0.0, [1.0; 3], 0.0), p(1.0, [1.0; 3], f32::MAX)]);
    all.push(("huge_sigma", huge.unwrap()));
    for (name, tf) in &all {
        let table = PreIntegratedTable::build(tf, 256);
        for &s_f in &ss {
            for &s_b in &ss {
                for &d in &ds {
                    let (c, a) = table.segment(s_f, s_b, d);
                    let ctx = format!("{name}: s_f={s_f} s_b={s_b} d={d} -> {c:?} {a}");
                    assert!(a.is_finite() && (0.0..=1.0).contains(&a), "{ctx}");
                    for ch in c {
                        assert!(ch.is_finite() && ch >= 0.0 && ch <= a + 1e-6, "{ctx}");
                    }
                    if d.is_nan() || d <= 0.0 {
                        assert_eq!((c, a), ([0.0; 3], 0.0), "{ctx}");
                    }
                    let (cr, ar) = segment_reference(tf, s_f as f64, s_b as f64, d as f64);
                    assert!(ar.is_finite() && (0.0..=1.0).contains(&ar), "ref {ctx}");
                    assert!(cr.iter().all(|v| v.is_finite()), "ref {ctx}");
                }
            }
        }
        // Clamping happens before the segment is formed.
        assert_eq!(table.segment(-1.0, 2.0, 0.7), table.segment(0.0, 1.0, 0.7));
        // Huge d through the step/ramp saturates.
        let (_, a) = table.segment(0.9, 0.95, 1e6);
        if *name != "spike" {
            assert!(a == 1.0, "{name}: {a}");
        }
    }
    let clear = TransferFunction::new(vec![p(0.0, [1.0; 3], 0.0), p(1.0, [0.5; 3], 0.0)]);
    let table = PreIntegratedTable::build(&clear.unwrap(), 16);
    for &s_f in &ss {
        for &s_b in &ss {
            assert_eq!(table.segment(s_f, s_b, 1e6), ([0.0; 3], 0.0));
        }
    }
}

#[test]
fn validation_errors_name_the_point() {
    assert!(matches!(TransferFunction::new(vec![]), Err(TfError::Empty)));
    let unsorted = TransferFunction::new(vec![p(0.0, [0.0; 3], 0.0), p(0.6, [0.0; 3], 1.0), p(0.4, [0.0; 3], 1.0)]);
    let msg = unsorted.unwrap_err().to_string();
    assert!(msg.contains("point 2") && msg.contains("0.4"), "{msg}");
    let dup = TransferFunction::new(vec![p(0.3, [0.0; 3], 0.0), p(0.3, [0.0; 3], 1.0)]);
    assert!(dup.unwrap_err().to_string().contains("point 1"));
    let nan = TransferFunction::new(vec![p(0.0, [0.0; 3], 0.0), p(1.0, [0.0; 3], f32::NAN)]);
    let msg = nan.unwrap_err().to_string();
    assert!(msg.contains("point 1") && msg.contains("NaN"), "{msg}");
    let neg = TransferFunction::new(vec![p(0.0, [0.0; 3], -1.0)]);
    assert!(neg.unwrap_err().to_string().contains("point 0"));
    let out = TransferFunction::new(vec![p(0.0, [0.0; 3], 0.0), p(1.5, [0.0; 3], 0.0)]);
    let msg = out.unwrap_err().to_string();
    assert!(msg.contains("point 1") && msg.contains("1.5"), "{msg}");
    let rgb = TransferFunction::new(vec![p(0.0, [0.0, f32::INFINITY, 0.0], 0.0)]);
    let msg = rgb.unwrap_err().to_string();
    assert!(msg.contains("point 0") && msg.contains("inf"), "{msg}");
}

#[test]
fn serde_round_trip_validates() {
    let tf = TransferFunction::default_scan();
    let json = serde_json::to_string(&tf).unwrap();
    let back: TransferFunction = serde_json::from_str(&json).unwrap();
    assert_eq!(back, tf);
    let bad = r#"[{"s":0.5,"rgb":[0,0,0],"sigma":1},{"s":0.2,"rgb":[0,0,0],"sigma":1}]"#;
    let err = serde_json::from_str::<TransferFunction>(bad).unwrap_err();
    assert!(err.to_string().contains("point 1"), "{err}");
}

#[test]
fn eval_is_piecewise_linear_and_clamped() {
    let tf = ramp();
    assert_eq!(tf.eval(-3.0), ([0.0, 0.2f32 as f64, 1.0], 0.0));
    assert_eq!(tf.eval(7.0), ([1.0, 1.0, 0.0], 20.0));
    let (c, s) = tf.eval(0.25);
    assert!((s - 4.0).abs() < 1e-12 && (c[0] - 0.4).abs() < 1e-7);
    assert_eq!(tf.points().len(), 3);
}

#[test]
fn reference_matches_closed_forms() {
    // Tolerance: 1e-9 for a constant TF: α = 1 − e^{−σd}, C = c·α.
    let mut worst = 0.0f64;
    for &(sigma, rgb) in &[(0.0f32, [0.3f32, 0.6, 0.9]), (0.5, [1.0, 0.0, 0.5]), (5.0, [0.2, 0.4, 0.8]), (20.0, [1.0, 1.0, 1.0])] {
        let tf = TransferFunction::new(vec![p(0.5, rgb, sigma)]).unwrap();
        for &d in &[0.0f64, 1e-6, 0.01, 0.3, 1.0, 4.0, 50.0] {
            for &(s_f, s_b) in &[(0.0, 1.0), (0.7, 0.2), (0.4, 0.4)] {
                let (c, a) = segment_reference(&tf, s_f, s_b, d);
                let a_exact = 1.0 - (-(sigma as f64) * d).exp();
                worst = worst.max((a - a_exact).abs());
                for ch in 0..3 {
                    worst = worst.max((c[ch] - rgb[ch] as f64 * a_exact).abs());
                }
            }
        }
    }
    // Linear σ with constant colour: α = 1 − exp(−d·(σ_f + σ_b)/2), C = c·α.
    let tf = TransferFunction::new(vec![p(0.0, [0.5; 3], 0.0), p(1.0, [0.5; 3], 10.0)]).unwrap();
    for &d in &[0.1f64, 1.0, 3.0] {
        let (c, a) = segment_reference(&tf, 0.2, 0.9, d);
        let a_exact = 1.0 - (-d * (2.0 + 9.0) / 2.0).exp();
        worst = worst.max((a - a_exact).abs());
        worst = worst.max((c[0] - 0.5 * a_exact).abs());
    }
    println!("reference closed-form worst error = {worst:.3e}");
    assert!(worst <= 1e-9, "{worst}");
}

#[test]
fn texel_layout_is_documented_one() {
    let tf = spike();
    let table = PreIntegratedTable::build(&tf, 8);
    let tx = table.texels();
    let (r, n) = (tx[0][0] as usize, tx[0][1] as usize);
    assert_eq!(r, 8);
    // Knots: the five control points (they already span [0,1]).
    assert_eq!(n, 5);
    assert_eq!(tx.len(), 1 + r + 2 * n);
    for (k, pt) in tf.points().iter().enumerate() {
        let a = tx[1 + r + 2 * k];
        let b = tx[2 + r + 2 * k];
        assert_eq!((a[0], a[1]), (pt.s, pt.sigma));
        assert_eq!([b[0], b[1], b[2]], pt.rgb);
    }
    // Cumulative Σ(1) = area of the tent = 20 · (1/256) / 2.
    let last = tx[1 + r + 2 * (n - 1)];
    assert!((last[2] as f64 - 20.0 / 512.0).abs() < 1e-6);
    // Bin 4 starts at s = 0.5, which lies in knot interval 1 ([0.5, 0.5 + 1/512]).
    assert_eq!(tx[1 + 4][0], 1.0);
}
