//! The quick bench's gates (`gigavoxels bench --quick`, run by `tests/bench.rs` in CI):
//! every converged view within its scene's FLIP budget against the area reference, above
//! its PSNR floor against the matched one, and its GPU picture within a FLIP margin of the
//! CPU twin's (issue 14).

use super::SceneResult;

/// A quick-mode error budget that failed.
#[derive(Clone, Debug)]
pub struct BudgetFailure(pub String);

/// The CI error budget of a quick-mode view at 96², FLIP mean against the *area*
/// reference: 0.15 at every view of every scene (issue 14). Measured on llvmpipe (Mesa
/// 25.0.7), the largest view of each scene: sphere 0.061 (deep zoom), slab 0.029 (inside),
/// cloud 0.037 (LOD transition), brain 0.021 (inside), `menger` 0.099 (inside), `default`
/// 0.142 (inside). The `default` scene's LOD-transition view, 0.121, was gated at 0.26 (and
/// 0.30) until the coarse levels stopped lighting the plateau their gradient reaches past a
/// ramp and the sponge's ramps were crossed at its faces' incidence (stop 29,
/// `src/reference/shading.rs`): 0.240 before. Before the coarse levels lit their unresolved
/// faces (stop 28) the two inside views were gated at 0.30 too (`default` 0.239, `menger`
/// 0.213); before the sponge's smallest cubes became 3 voxels and the truth's gradient the
/// filter of its hard steps, every view of both scenes was gated at 0.35 (it was 0.45, then
/// 0.40).
pub const QUICK_BUDGET: f64 = 0.15;

/// The quick mode's floor on every converged view's PSNR against the *matched* reference
/// (the engine's own error), dB: 1.5 dB under the smallest view measured at 96² on
/// llvmpipe (sphere 35.8, slab 50.5, cloud 35.4, brain 38.0, menger 22.8, default 23.1; the
/// Menger scenes' filtered coarse levels are far from the point-sampled finest data at a
/// distance, which is what the area reference is for; with smallest cubes of one voxel
/// they measured 16.3 and 15.5, with their unresolved faces unlit 20.7 and 18.9, with the
/// plateau past their ramps lit (stop 28) 22.8 and 20.4).
pub fn matched_floor(scene: &str) -> f64 {
    match scene {
        "sphere" => 34.3,
        "slab" => 49.0,
        "cloud" => 33.9,
        "brain" => 36.5,
        "menger" => 21.3,
        "default" => 21.6,
        _ => 0.0,
    }
}

/// Most a GPU view's picture may differ from the CPU twin's at the same view, FLIP mean,
/// checked on the two pictures (both ways: a GPU picture *better* than the twin's is as wrong
/// as a worse one; the twin defines "correct"). Measured at 40² on llvmpipe (Mesa 25.0.7):
/// 0.0028 at the overviews (the 8-bit capture's rounding against the f32 twin), up to 0.0101
/// at the sphere's deep zoom; twice that is the bound. At 96²: 0.0003–0.0103 (the sphere's
/// deep zoom again); 0.0003–0.0143 (the sphere's inside view) after the shading gradient's
/// blend was narrowed to half the mip fraction.
pub const TWIN_MARGIN: f64 = 0.02;

/// Checks the quick mode's budgets: every view converged, within [`QUICK_BUDGET`] of the
/// area reference and above [`matched_floor`] against the matched one, and its picture
/// within [`TWIN_MARGIN`] of the CPU twin's at the same view.
pub fn check_budgets(results: &[SceneResult]) -> Vec<BudgetFailure> {
    let mut out = Vec::new();
    for s in results {
        for r in s.rows.iter().filter(|r| r.renderer == "gigavoxels" && r.knob == "baseline") {
            if !r.converged {
                out.push(BudgetFailure(format!("{}/{}: did not converge", r.scene, r.view)));
            }
            if !(r.error.flip_mean <= QUICK_BUDGET) {
                out.push(BudgetFailure(format!(
                    "{}/{}: FLIP mean {:.4} against the area reference exceeds the budget {QUICK_BUDGET}",
                    r.scene, r.view, r.error.flip_mean
                )));
            }
            let floor = matched_floor(&r.scene);
            if !(r.matched.psnr >= floor) {
                out.push(BudgetFailure(format!(
                    "{}/{}: PSNR {:.2} dB against the matched reference is under the floor {floor} dB",
                    r.scene, r.view, r.matched.psnr
                )));
            }
            match s.rows.iter().find(|c| c.renderer == "cpu" && c.view == r.view).and_then(|c| c.twin_flip) {
                Some(f) if f <= TWIN_MARGIN => {}
                Some(f) => {
                    out.push(BudgetFailure(format!("{}/{}: the GPU picture differs from the CPU twin's by FLIP {f:.4} > {TWIN_MARGIN}", r.scene, r.view)))
                }
                None => out.push(BudgetFailure(format!("{}/{}: no CPU twin picture to compare", r.scene, r.view))),
            }
        }
    }
    out
}
