//! The three losses of paper eqs. (5)-(10), batched, numerically stable.
//!
//! Shapes: means [B, K, 2], covs [B, K, 3] as (xx, xy, yy), weights [B, K] in (0, 1];
//! points [B, P, 2] with a 0/1 mask [B, P] (V_t padded to P); free cells [B, F, 2] with a mask
//! [B, F]. Every loss returns one value per sample, [B].
//!
//! Stability: log(1 - q) = log_sigmoid((m - tau) / s) never forms 1 - q; log p_cover =
//! log(1 - exp(S)) uses log(-S) + S/2 when S is near 0 (a point barely covered), so an
//! uncovered point keeps a gradient; the NLL is a log-sum-exp over components.

use burn::prelude::*;
use burn::tensor::activation::log_sigmoid;

/// Mixture parameters in tensors.
#[derive(Clone, Debug)]
pub struct MixtureTensors {
    pub means: Tensor<3>,
    pub covs: Tensor<3>,
    pub weights: Tensor<2>,
}

/// Squared Mahalanobis distance of every point to every component: [B, P, K].
pub fn mahalanobis(m: &MixtureTensors, points: Tensor<3>) -> Tensor<3> {
    let [b, k, _] = m.means.dims();
    let p = points.dims()[1];
    let px = points.clone().slice([0..b, 0..p, 0..1]); // [B, P, 1]
    let py = points.slice([0..b, 0..p, 1..2]);
    let mx = m.means.clone().slice([0..b, 0..k, 0..1]).reshape([b, 1, k]);
    let my = m.means.clone().slice([0..b, 0..k, 1..2]).reshape([b, 1, k]);
    let xx = m.covs.clone().slice([0..b, 0..k, 0..1]).reshape([b, 1, k]);
    let xy = m.covs.clone().slice([0..b, 0..k, 1..2]).reshape([b, 1, k]);
    let yy = m.covs.clone().slice([0..b, 0..k, 2..3]).reshape([b, 1, k]);
    let det = xx.clone() * yy.clone() - xy.clone() * xy.clone();
    let dx = px - mx;
    let dy = py - my;
    (yy * dx.clone().powi_scalar(2) - xy * dx * dy.clone() * 2.0 + xx * dy.powi_scalar(2)) / det
}

/// log det Sigma per component: [B, K].
fn log_det(m: &MixtureTensors) -> Tensor<2> {
    let [b, k, _] = m.covs.dims();
    let c = |i: usize| m.covs.clone().slice([0..b, 0..k, i..i + 1]).reshape([b, k]);
    (c(0) * c(2) - c(1).powi_scalar(2)).log()
}

fn masked_mean(values: Tensor<2>, mask: Tensor<2>) -> Tensor<1> {
    let count = mask.clone().sum_dim(1).clamp_min(1.0);
    let [b, _] = values.dims();
    ((values * mask).sum_dim(1) / count).reshape([b])
}

/// log(1 - exp(s)) for s <= 0, with a series where s is close to 0.
fn log1m_exp(s: Tensor<3>) -> Tensor<3> {
    let near = s.clone().greater_elem(-1e-3);
    let direct = (s.clone().exp().neg() + 1.0).clamp_min(1e-30).log();
    let series = s.clone().neg().clamp_min(1e-30).log() + s * 0.5;
    direct.mask_where(near, series)
}

/// Inclusion loss, eqs. (5)-(7): mean over V_t of -log p_cover.
pub fn inclusion(m: &MixtureTensors, points: Tensor<3>, mask: Tensor<2>, tau: f64, s: f64) -> Tensor<1> {
    inclusion_by(m, points, mask, None, tau, s)
}

/// `inclusion` where sample p may only be covered by the components `allowed` [B, P, K] marks
/// with 1 (those of its own obstacle's clusters), or by any when `allowed` is None.
pub fn inclusion_by(
    m: &MixtureTensors,
    points: Tensor<3>,
    mask: Tensor<2>,
    allowed: Option<Tensor<3>>,
    tau: f64,
    s: f64,
) -> Tensor<1> {
    let [b, p, _] = points.dims();
    let k = m.weights.dims()[1];
    let mut log_not_q = log_sigmoid((mahalanobis(m, points) - tau) / s); // log(1 - q_i(y)): [B, P, K]
    if let Some(a) = allowed {
        log_not_q = log_not_q * a;
    }
    let weighted = (log_not_q * m.weights.clone().reshape([b, 1, k])).sum_dim(2); // S: [B, P, 1]
    let log_cover = log1m_exp(weighted.clamp_max(0.0)).reshape([b, p]);
    masked_mean(log_cover.neg(), mask)
}

/// Mixture negative log-likelihood, eq. (8), with pi_i = w_i / sum w_j.
pub fn nll(m: &MixtureTensors, points: Tensor<3>, mask: Tensor<2>) -> Tensor<1> {
    let [b, p, _] = points.dims();
    let k = m.weights.dims()[1];
    let log_pi = (m.weights.clone() / m.weights.clone().sum_dim(1)).log().reshape([b, 1, k]);
    let log_norm = (log_det(m) * 0.5 + (2.0 * std::f64::consts::PI).ln()).reshape([b, 1, k]);
    let terms = log_pi - mahalanobis(m, points) * 0.5 - log_norm; // [B, P, K]
    let top = terms.clone().max_dim(2);
    let lse = ((terms - top.clone()).exp().sum_dim(2).log() + top).reshape([b, p]);
    masked_mean(lse.neg(), mask)
}

/// Empty-space penalty, eqs. (9)-(10), focal-style: phi(p) = p^gamma * (-log(1 - p)) over the
/// free cells, p the (unweighted) union of the soft memberships.
pub fn empty(
    m: &MixtureTensors,
    cells: Tensor<3>,
    mask: Tensor<2>,
    tau: f64,
    s: f64,
    gamma: f64,
) -> Tensor<1> {
    let [b, f, _] = cells.dims();
    let log_not = log_sigmoid((mahalanobis(m, cells) - tau) / s).sum_dim(2).reshape([b, f]); // log(1 - p_union)
    let p_union = log_not.clone().exp().neg() + 1.0;
    masked_mean(p_union.clamp_min(0.0).powf_scalar(gamma) * log_not.neg(), mask)
}

/// The tail that split-conformal calibration ranks (slot heads), from `step_needs`: hinged in
/// log space at 1, zero when a step's tail is covered as trained, ln(scale) otherwise. It
/// pushes on the samples that would set the calibrated scale.
pub fn tail(needs: Tensor<1>) -> Tensor<1> {
    needs.clamp_min(1.0).log()
}

/// Per step, the mean of the largest `frac` of the V_t samples' needed scales (d^2 / tau to the
/// nearest component whose `present` [B, 1, K] is 1, or [B, P, K] per sample): about the
/// scale at which the step is valid. [B].
pub fn step_needs(
    m: &MixtureTensors,
    points: Tensor<3>,
    mask: Tensor<2>,
    present: Tensor<3>,
    tau: f64,
    frac: f64,
) -> Tensor<1> {
    let [b, p, _] = points.dims();
    let absent = (present.neg() + 1.0) * 1e4;
    let need = (mahalanobis(m, points) / tau + absent).min_dim(2).reshape([b, p]) * mask;
    let top = ((p as f64 * frac).ceil() as usize).clamp(1, p);
    need.topk(top, 1).mean_dim(1).reshape([b])
}

/// The batch's mean area at the scale calibration would serve it at: the mean of the `top`
/// largest step needs (the batch's stand-in for the conformal quantile) times each step's
/// area at scale 1 (`area` [B], `needs` [B]). Its gradient enlarges the hard steps' sets
/// through the scale and shrinks every set through its area, so training weighs the two as
/// serving will: a step no set covers cheaply inflates every step's set. [1].
pub fn calibrated_area(area: Tensor<1>, needs: Tensor<1>, top: usize) -> Tensor<1> {
    let [b] = needs.dims();
    let scale = needs.topk(top.clamp(1, b), 0).mean();
    area.mean() * scale
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        Device::flex()
    }

    fn t3(v: Vec<f32>, shape: [usize; 3], d: &Device) -> Tensor<3> {
        Tensor::from_data(TensorData::new(v, shape), d)
    }

    fn t2(v: Vec<f32>, shape: [usize; 2], d: &Device) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, shape), d)
    }

    fn scalar(t: Tensor<1>) -> f64 {
        t.into_data().try_into_vec_as::<f64>().unwrap()[0]
    }

    /// One unit component at the origin with weight `w`.
    fn unit(w: f32, d: &Device) -> MixtureTensors {
        MixtureTensors {
            means: t3(vec![0.0, 0.0], [1, 1, 2], d),
            covs: t3(vec![1.0, 0.0, 1.0], [1, 1, 3], d),
            weights: t2(vec![w], [1, 1], d),
        }
    }

    #[test]
    fn mahalanobis_by_hand() {
        let d = dev();
        let m = MixtureTensors {
            means: t3(vec![1.0, 2.0], [1, 1, 2], &d),
            covs: t3(vec![4.0, 0.0, 1.0], [1, 1, 3], &d),
            weights: t2(vec![1.0], [1, 1], &d),
        };
        let v = mahalanobis(&m, t3(vec![3.0, 2.0, 1.0, 4.0], [1, 2, 2], &d))
            .into_data()
            .try_into_vec_as::<f64>()
            .unwrap();
        // (2^2)/4 = 1; (2^2)/1 = 4.
        assert!((v[0] - 1.0).abs() < 1e-6 && (v[1] - 4.0).abs() < 1e-6, "{v:?}");
    }

    #[test]
    fn inclusion_by_hand() {
        let d = dev();
        let (tau, s) = (5.991f64, 1.0f64);
        // A point at distance 1 (m = 1): q = sigmoid(4.991); p_cover = 1 - (1 - q)^w.
        let pts = t3(vec![1.0, 0.0], [1, 1, 2], &d);
        let mask = t2(vec![1.0], [1, 1], &d);
        for w in [1.0f64, 0.5] {
            let q = 1.0 / (1.0 + (-(tau - 1.0) / s).exp());
            let want = -(1.0 - (1.0 - q).powf(w)).ln();
            let got = scalar(inclusion(&unit(w as f32, &d), pts.clone(), mask.clone(), tau, s));
            assert!((got - want).abs() < 1e-5, "w {w}: {got} vs {want}");
        }
        // Far away: q ~ exp(-(m - tau)/s), -log p_cover ~ (m - tau)/s - log w, no infinity.
        let far = scalar(inclusion(&unit(1.0, &d), t3(vec![8.0, 0.0], [1, 1, 2], &d), mask.clone(), tau, s));
        assert!((far - (64.0 - tau)).abs() < 1e-2, "{far}");
        // Masked points do not count.
        let two = t3(vec![1.0, 0.0, 50.0, 0.0], [1, 2, 2], &d);
        let masked = scalar(inclusion(&unit(1.0, &d), two, t2(vec![1.0, 0.0], [1, 2], &d), tau, s));
        let single = scalar(inclusion(&unit(1.0, &d), pts, mask, tau, s));
        assert!((masked - single).abs() < 1e-6);
    }

    #[test]
    fn nll_by_hand() {
        let d = dev();
        // Two components with weights 1 and 3 (pi 0.25, 0.75), unit covariances, the point at
        // the first one's mean and 2 from the second's.
        let m = MixtureTensors {
            means: t3(vec![0.0, 0.0, 2.0, 0.0], [1, 2, 2], &d),
            covs: t3(vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0], [1, 2, 3], &d),
            weights: t2(vec![0.2, 0.6], [1, 2], &d),
        };
        let n = |m2: f64| (-0.5 * m2).exp() / (2.0 * std::f64::consts::PI);
        let want = -(0.25 * n(0.0) + 0.75 * n(4.0)).ln();
        let got = scalar(nll(&m, t3(vec![0.0, 0.0], [1, 1, 2], &d), t2(vec![1.0], [1, 1], &d)));
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn empty_by_hand() {
        let d = dev();
        let (tau, s, g) = (5.991f64, 1.0f64, 2.0f64);
        let cells = t3(vec![2.0, 0.0], [1, 1, 2], &d);
        let p = 1.0 / (1.0 + (-(tau - 4.0) / s).exp());
        let want = p.powf(g) * -(1.0 - p).ln();
        let got = scalar(empty(&unit(1.0, &d), cells, t2(vec![1.0], [1, 1], &d), tau, s, g));
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    }

    #[test]
    fn no_nan_for_far_points_or_near_singular_covariances() {
        let d = dev();
        let m = MixtureTensors {
            means: t3(vec![0.0, 0.0], [1, 1, 2], &d),
            covs: t3(vec![1e-4, 0.0, 1e-4], [1, 1, 3], &d),
            weights: t2(vec![1e-4], [1, 1], &d),
        };
        let pts = t3(vec![1e3, -1e3, 0.0, 1e-3], [1, 2, 2], &d);
        let mask = t2(vec![1.0, 1.0], [1, 2], &d);
        for v in [
            scalar(inclusion(&m, pts.clone(), mask.clone(), 5.991, 1.0)),
            scalar(nll(&m, pts.clone(), mask.clone())),
            scalar(empty(&m, pts, mask, 5.991, 1.0, 2.0)),
        ] {
            assert!(v.is_finite(), "{v}");
        }
    }

    #[test]
    fn tail_by_hand() {
        let d = dev();
        // Unit component at the origin, tau 1: samples at distance 0.5, 1, 2 and 3 need 0.25, 1,
        // 4 and 9. frac 0.5 -> the top two: (4 + 9) / 2 = 6.5 -> ln 6.5.
        let pts = t3(vec![0.5, 0.0, 1.0, 0.0, 2.0, 0.0, 3.0, 0.0], [1, 4, 2], &d);
        let mask = t2(vec![1.0; 4], [1, 4], &d);
        let present = t2(vec![1.0], [1, 1], &d);
        let got = scalar(tail(step_needs(
            &unit(1.0, &d),
            pts.clone(),
            mask.clone(),
            present.unsqueeze_dim(1),
            1.0,
            0.5,
        )));
        assert!((got - 6.5f64.ln()).abs() < 1e-5, "{got}");
        // Covered tail: zero. An absent component covers nothing.
        let inside = t3(vec![0.1, 0.0, 0.2, 0.0], [1, 2, 2], &d);
        let m2 = t2(vec![1.0; 2], [1, 2], &d);
        assert_eq!(
            scalar(tail(step_needs(
                &unit(1.0, &d),
                inside.clone(),
                m2.clone(),
                t3(vec![1.0], [1, 1, 1], &d),
                1.0,
                0.5
            ))),
            0.0
        );
        assert!(
            scalar(tail(step_needs(&unit(1.0, &d), inside, m2, t3(vec![0.0], [1, 1, 1], &d), 1.0, 0.5)))
                > 9.0
        );
    }

    #[test]
    fn calibrated_area_is_the_mean_area_at_the_hardest_steps_scale() {
        let d = dev();
        let t1 = |v: Vec<f32>| Tensor::<1>::from_data(TensorData::new(v.clone(), [v.len()]), &d);
        // Areas 1, 2, 3 (mean 2); needs 0.5, 4, 2: the top one sets the scale (4), top two 3.
        let (area, needs) = (t1(vec![1.0, 2.0, 3.0]), t1(vec![0.5, 4.0, 2.0]));
        assert!((scalar(calibrated_area(area.clone(), needs.clone(), 1)) - 8.0).abs() < 1e-5);
        assert!((scalar(calibrated_area(area.clone(), needs.clone(), 2)) - 6.0).abs() < 1e-5);
        assert!((scalar(calibrated_area(area, needs, 9)) - 2.0 * 6.5 / 3.0).abs() < 1e-5, "top clamps to B");
    }

    #[test]
    fn a_sample_is_covered_only_by_the_components_it_is_assigned_to() {
        let d = dev();
        // Two unit components, at the origin and at (10, 0); one sample on each.
        let m = MixtureTensors {
            means: t3(vec![0.0, 0.0, 10.0, 0.0], [1, 2, 2], &d),
            covs: t3(vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0], [1, 2, 3], &d),
            weights: t2(vec![1.0, 1.0], [1, 2], &d),
        };
        let pts = t3(vec![0.0, 0.0, 10.0, 0.0], [1, 2, 2], &d);
        let mask = t2(vec![1.0, 1.0], [1, 2], &d);
        let any = scalar(inclusion(&m, pts.clone(), mask.clone(), 5.991, 0.5));
        let own = t3(vec![1.0, 0.0, 0.0, 1.0], [1, 2, 2], &d);
        let crossed = t3(vec![0.0, 1.0, 1.0, 0.0], [1, 2, 2], &d);
        let by_own = scalar(inclusion_by(&m, pts.clone(), mask.clone(), Some(own), 5.991, 0.5));
        let by_crossed = scalar(inclusion_by(&m, pts, mask, Some(crossed), 5.991, 0.5));
        assert!((any - by_own).abs() < 1e-4, "{any} vs {by_own}");
        // Each sample now only counts the other obstacle's component, 10 m away.
        assert!(by_crossed > 5.0 && any < 0.01, "{by_crossed} {any}");
    }

    /// Central differences against autodiff for all three losses w.r.t. means and covariances.
    #[test]
    fn gradients_match_finite_differences() {
        let ad = Device::flex().autodiff();
        let plain = Device::flex();
        let means = vec![0.3f32, -0.2, 1.1, 0.4];
        let covs = vec![0.5f32, 0.1, 0.4, 0.3, -0.05, 0.6];
        let weights = vec![0.7f32, 0.4];
        let pts = vec![0.5f32, 0.0, 1.5, 0.5, -0.5, -0.5, 3.0, 1.0];
        let free = vec![2.0f32, -1.0, 0.0, 1.5];
        let loss = |mv: &[f32], cv: &[f32], d: &Device| -> Tensor<1> {
            let m = MixtureTensors {
                means: t3(mv.to_vec(), [1, 2, 2], d),
                covs: t3(cv.to_vec(), [1, 2, 3], d),
                weights: t2(weights.clone(), [1, 2], d),
            };
            let p = t3(pts.clone(), [1, 4, 2], d);
            let pm = t2(vec![1.0; 4], [1, 4], d);
            let f = t3(free.clone(), [1, 2, 2], d);
            let fm = t2(vec![1.0; 2], [1, 2], d);
            inclusion(&m, p.clone(), pm.clone(), 5.991, 1.0)
                + nll(&m, p, pm) * 0.1
                + empty(&m, f, fm, 5.991, 1.0, 2.0)
        };
        let mt = t3(means.clone(), [1, 2, 2], &ad).require_grad();
        let ct = t3(covs.clone(), [1, 2, 3], &ad).require_grad();
        let m =
            MixtureTensors { means: mt.clone(), covs: ct.clone(), weights: t2(weights.clone(), [1, 2], &ad) };
        let p = t3(pts.clone(), [1, 4, 2], &ad);
        let pm = t2(vec![1.0; 4], [1, 4], &ad);
        let f = t3(free.clone(), [1, 2, 2], &ad);
        let fm = t2(vec![1.0; 2], [1, 2], &ad);
        let total = inclusion(&m, p.clone(), pm.clone(), 5.991, 1.0)
            + nll(&m, p, pm) * 0.1
            + empty(&m, f, fm, 5.991, 1.0, 2.0);
        let grads = total.backward();
        let gm = mt.grad(&grads).unwrap().into_data().try_into_vec_as::<f64>().unwrap();
        let gc = ct.grad(&grads).unwrap().into_data().try_into_vec_as::<f64>().unwrap();
        let h = 1e-3f32;
        let value = |mv: &[f32], cv: &[f32]| scalar(loss(mv, cv, &plain));
        for i in 0..means.len() {
            let (mut a, mut b) = (means.clone(), means.clone());
            a[i] += h;
            b[i] -= h;
            let fd = (value(&a, &covs) - value(&b, &covs)) / (2.0 * h as f64);
            assert!((fd - gm[i]).abs() < 2e-2 * (1.0 + fd.abs()), "mean {i}: fd {fd} vs {}", gm[i]);
        }
        for i in 0..covs.len() {
            let (mut a, mut b) = (covs.clone(), covs.clone());
            a[i] += h;
            b[i] -= h;
            let fd = (value(&means, &a) - value(&means, &b)) / (2.0 * h as f64);
            assert!((fd - gc[i]).abs() < 2e-2 * (1.0 + fd.abs()), "cov {i}: fd {fd} vs {}", gc[i]);
        }
    }
}
