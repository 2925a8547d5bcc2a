#pragma once
// EWA projection of one Gaussian and its backward (docs/DESIGN.md, "Track
// extension"). Internal to the splatting library.

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

#include "densesfm/splatting/raster_kernels.h"
#include "densesfm/splatting/rasterizer.h"

namespace densesfm {

template <typename T>
struct ProjectionConstants {
  T lim_x_neg, lim_x_pos, lim_y_neg, lim_y_pos;  // Jacobian clamp on x/z and y/z.
  T near_plane;
  Eigen::Matrix<T, 3, 1> center;
};

template <typename T>
ProjectionConstants<T> MakeProjectionConstants(const RenderCamera<T>& cam,
                                               const RenderSettings& settings) {
  ProjectionConstants<T> pc;
  // gsplat's asymmetric limits: the image border plus 30% of the half field of view.
  const T tan_x = T(0.5) * T(cam.width) / cam.fx, tan_y = T(0.5) * T(cam.height) / cam.fy;
  pc.lim_x_pos = (T(cam.width) - cam.cx) / cam.fx + T(0.3) * tan_x;
  pc.lim_x_neg = cam.cx / cam.fx + T(0.3) * tan_x;
  pc.lim_y_pos = (T(cam.height) - cam.cy) / cam.fy + T(0.3) * tan_y;
  pc.lim_y_neg = cam.cy / cam.fy + T(0.3) * tan_y;
  pc.near_plane = T(settings.near_plane);
  pc.center = cam.Center();
  return pc;
}

constexpr double kDilation = 0.3;  // px², added to the 2D covariance.

template <typename T>
Eigen::Matrix<T, 3, 3> QuatToRotation(T w, T x, T y, T z) {
  Eigen::Matrix<T, 3, 3> R;
  R << T(1) - T(2) * (y * y + z * z), T(2) * (x * y - w * z), T(2) * (x * z + w * y),
      T(2) * (x * y + w * z), T(1) - T(2) * (x * x + z * z), T(2) * (y * z - w * x),
      T(2) * (x * z - w * y), T(2) * (y * z + w * x), T(1) - T(2) * (x * x + y * y);
  return R;
}

// Quantities of the projection that forward and backward share.
template <typename T>
struct ProjectionState {
  Eigen::Matrix<T, 3, 1> t_c;  // Camera-space mean.
  Eigen::Matrix<T, 3, 3> Rq, M, Sigma_c;
  Eigen::Matrix<T, 3, 1> scale;
  Eigen::Matrix<T, 2, 3> J;
  T tx, ty;  // Clamped x, y used in J.
  bool clamp_x, clamp_y;
  T qnorm;
  Eigen::Matrix<T, 4, 1> qhat;
  Eigen::Matrix<T, 2, 2> Sigma2;  // Dilated.
  T det;
  Eigen::Matrix<T, 2, 2> Q;    // Conic.
  Eigen::Matrix<T, 3, 1> dir;  // View direction for SH (unit), dir_norm its length.
  T dir_norm;
  T raw_rgb[3];  // Before the max(0, .) clamp.
};

// The perspective Jacobian at camera-space point t_c with gsplat's clamp of
// x/z and y/z (docs/DESIGN.md, "Track extension").
template <typename T>
void ProjectionJacobian(const Eigen::Matrix<T, 3, 1>& t_c, const RenderCamera<T>& cam,
                        const ProjectionConstants<T>& pc, ProjectionState<T>* st) {
  const T x = t_c.x(), y = t_c.y(), z = t_c.z();
  const T rx = x / z, ry = y / z;
  st->clamp_x = rx < -pc.lim_x_neg || rx > pc.lim_x_pos;
  st->clamp_y = ry < -pc.lim_y_neg || ry > pc.lim_y_pos;
  st->tx = z * std::clamp(rx, -pc.lim_x_neg, pc.lim_x_pos);
  st->ty = z * std::clamp(ry, -pc.lim_y_neg, pc.lim_y_pos);
  st->J << cam.fx / z, T(0), -cam.fx * st->tx / (z * z), T(0), cam.fy / z,
      -cam.fy * st->ty / (z * z);
}

// Dilates Sigma2 and inverts it; false when degenerate.
template <typename T>
bool DilateAndInvert(ProjectionState<T>* st) {
  st->Sigma2(0, 0) += T(kDilation);
  st->Sigma2(1, 1) += T(kDilation);
  const T a = st->Sigma2(0, 0), b = st->Sigma2(0, 1), c = st->Sigma2(1, 1);
  st->det = a * c - b * b;
  if (!(st->det > T(0))) return false;
  st->Q << c / st->det, -b / st->det, -b / st->det, a / st->det;
  return true;
}

// View-dependent colour, SH degree 0 (DC) or 1, before the max(0, .) clamp.
template <typename T>
void ShColor(const GaussiansT<T>& g, size_t i, const ProjectionConstants<T>& pc, int sh_degree,
             ProjectionState<T>* st) {
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> mu(&g.mean[3 * i]);
  const T* f = &g.sh[static_cast<size_t>(g.sh_stride()) * i];
  const Eigen::Matrix<T, 3, 1> v = mu - pc.center;
  st->dir_norm = v.norm();
  st->dir = st->dir_norm > T(0) ? Eigen::Matrix<T, 3, 1>(v / st->dir_norm)
                                : Eigen::Matrix<T, 3, 1>(T(0), T(0), T(1));
  for (int ch = 0; ch < 3; ++ch) {
    T value = T(kShC0) * f[ch];
    if (sh_degree >= 1 && g.sh_degree >= 1) {
      value +=
          T(kShC1) * (-st->dir.y() * f[3 + ch] + st->dir.z() * f[6 + ch] - st->dir.x() * f[9 + ch]);
    }
    st->raw_rgb[ch] = value + T(0.5);
  }
}

// Fills the whole state the backward needs; returns false when culled (behind
// the near plane or degenerate).
template <typename T>
bool ComputeProjection(const GaussiansT<T>& g, size_t i, const RenderCamera<T>& cam,
                       const ProjectionConstants<T>& pc, int sh_degree, ProjectionState<T>* st) {
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> mu(&g.mean[3 * i]);
  st->t_c = cam.rotation * mu + cam.translation;
  if (!(st->t_c.z() >= pc.near_plane)) return false;
  for (int j = 0; j < 3; ++j) st->scale[j] = std::exp(g.log_scale[3 * i + j]);
  const T* q = &g.quat[4 * i];
  st->qnorm = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
  if (!(st->qnorm > T(0))) return false;
  st->qhat << q[0] / st->qnorm, q[1] / st->qnorm, q[2] / st->qnorm, q[3] / st->qnorm;
  st->Rq = QuatToRotation(st->qhat[0], st->qhat[1], st->qhat[2], st->qhat[3]);
  st->M = st->Rq * st->scale.asDiagonal();
  st->Sigma_c = cam.rotation * (st->M * st->M.transpose()) * cam.rotation.transpose();
  ProjectionJacobian(st->t_c, cam, pc, st);
  st->Sigma2 = st->J * st->Sigma_c * st->J.transpose();
  if (!DilateAndInvert(st)) return false;
  ShColor(g, i, pc, sh_degree, st);
  return true;
}

// The forward's projection of Gaussian i to its splat and depth (x0 > x1 when
// it is not drawn). Gaussians whose 3-sigma square provably misses the image
// stop before their covariance (30-50 % of a scene per training view), and
// isotropic ones (every SfM Gaussian; rotation is irrelevant for them) skip
// the rotation: Sigma_c = s^2 I, so Sigma2 = s^2 J J^T.
template <typename T>
void ProjectGaussian(const GaussiansT<T>& g, size_t i, const RenderCamera<T>& cam,
                     const ProjectionConstants<T>& pc, int sh_degree, Splat<T>* s, T* depth) {
  s->x0 = 1;
  s->x1 = 0;
  s->y0 = 1;
  s->y1 = 0;
  *depth = T(0);
  ProjectionState<T> state;
  ProjectionState<T>* st = &state;
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> mu(&g.mean[3 * i]);
  st->t_c = cam.rotation * mu + cam.translation;
  if (!(st->t_c.z() >= pc.near_plane)) return;
  const T* q = &g.quat[4 * i];
  const T qnorm2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
  if (!(qnorm2 > T(0))) return;
  ProjectionJacobian(st->t_c, cam, pc, st);
  const Eigen::Matrix<T, 2, 3>& J = st->J;
  const T* ls = &g.log_scale[3 * i];
  // Cull test with a bound on the radius below: lambda <= trace(Sigma2) +
  // sqrt(0.1) and trace(J Sigma_c J^T) <= s_max^2 ||J||_F^2. NaNs fall through
  // to the exact test.
  const T s_max2 = std::exp(T(2) * std::max({ls[0], ls[1], ls[2]}));
  const T z = st->t_c.z();
  const T u = cam.fx * st->t_c.x() / z + cam.cx, v = cam.fy * st->t_c.y() / z + cam.cy;
  {
    const T j2 = J(0, 0) * J(0, 0) + J(0, 2) * J(0, 2) + J(1, 1) * J(1, 1) + J(1, 2) * J(1, 2);
    const T bound = (s_max2 * j2 + T(2 * kDilation) + T(0.32)) * T(1.001);
    const T r_max = T(3) * std::sqrt(bound) + T(1);
    if (u + r_max < T(0) || v + r_max < T(0) || u - r_max > T(cam.width) ||
        v - r_max > T(cam.height)) {
      return;
    }
  }
  // Sigma2 = [a b; b c] in scalars: Eigen's 2x2 result was stored lane by
  // lane and reloaded as a vector, a store-forwarding stall per Gaussian.
  T a, b, c;
  if (ls[0] == ls[1] && ls[1] == ls[2]) {
    a = s_max2 * (J(0, 0) * J(0, 0) + J(0, 2) * J(0, 2));
    b = s_max2 * J(0, 2) * J(1, 2);
    c = s_max2 * (J(1, 1) * J(1, 1) + J(1, 2) * J(1, 2));
  } else {
    // Rows of J W M, M = Rq diag(s): Sigma2 = (J W M)(J W M)^T.
    const T qn = std::sqrt(qnorm2);
    const Eigen::Matrix<T, 3, 3> Rq = QuatToRotation(q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn);
    const T sc[3] = {std::exp(ls[0]), std::exp(ls[1]), std::exp(ls[2])};
    T jw0[3], jw1[3];  // Rows of J W (J's zero entries skipped).
    for (int m = 0; m < 3; ++m) {
      jw0[m] = J(0, 0) * cam.rotation(0, m) + J(0, 2) * cam.rotation(2, m);
      jw1[m] = J(1, 1) * cam.rotation(1, m) + J(1, 2) * cam.rotation(2, m);
    }
    T row0[3], row1[3];
    for (int k = 0; k < 3; ++k) {
      T w0 = T(0), w1 = T(0);
      for (int m = 0; m < 3; ++m) {
        w0 += jw0[m] * Rq(m, k);
        w1 += jw1[m] * Rq(m, k);
      }
      row0[k] = w0 * sc[k];
      row1[k] = w1 * sc[k];
    }
    a = row0[0] * row0[0] + row0[1] * row0[1] + row0[2] * row0[2];
    b = row0[0] * row1[0] + row0[1] * row1[1] + row0[2] * row1[2];
    c = row1[0] * row1[0] + row1[1] * row1[1] + row1[2] * row1[2];
  }
  a += T(kDilation);
  c += T(kDilation);
  const T det = a * c - b * b;
  if (!(det > T(0))) return;
  ShColor(g, i, pc, sh_degree, st);
  s->u = u;
  s->v = v;
  s->conic[0] = c / det;
  s->conic[1] = -b / det;
  s->conic[2] = a / det;
  s->opacity = i < g.num_fixed ? T(1) : T(1) / (T(1) + std::exp(-g.opacity_logit[i]));
  for (int ch = 0; ch < 3; ++ch) s->rgb[ch] = std::max(T(0), st->raw_rgb[ch]);
  *depth = z;
  const T mid = T(0.5) * (a + c);
  const T lambda = mid + std::sqrt(std::max(T(0.1), mid * mid - det));
  const T r = std::ceil(T(3) * std::sqrt(lambda));
  // Pixel j's centre is j + 0.5; a Gaussian is in view when some centre lies
  // within [u - r, u + r]² (the 3-sigma square, as in 3DGS).
  const T fx0 = std::ceil(s->u - r - T(0.5)), fx1 = std::floor(s->u + r - T(0.5));
  const T fy0 = std::ceil(s->v - r - T(0.5)), fy1 = std::floor(s->v + r - T(0.5));
  if (!(fx1 >= T(0) && fy1 >= T(0) && fx0 <= T(cam.width - 1) && fy0 <= T(cam.height - 1))) {
    return;
  }
  // The pixels it is drawn on: that square cut to the bounding box of the
  // ellipse where alpha can reach 1/255 (Mahalanobis² 2 t, t = log(255
  // opacity); per-axis extents sqrt(2 t Sigma_xx), sqrt(2 t Sigma_yy)).
  // Everything cut off fails the kernels' alpha test anyway, so results are
  // unchanged; low-opacity and elongated Gaussians touch far fewer tiles.
  raster_internal::SetAlphaSupport(s);
  const T t = std::max(s->alpha_threshold, T(0));
  const T ex = std::min(r, std::sqrt(T(2) * t * a) * T(1.001) + T(1e-3));
  const T ey = std::min(r, std::sqrt(T(2) * t * c) * T(1.001) + T(1e-3));
  const T W1 = T(cam.width - 1), H1 = T(cam.height - 1);
  T tx0 = std::max(std::ceil(s->u - ex - T(0.5)), T(0));
  T tx1 = std::min(std::floor(s->u + ex - T(0.5)), W1);
  T ty0 = std::max(std::ceil(s->v - ey - T(0.5)), T(0));
  T ty1 = std::min(std::floor(s->v + ey - T(0.5)), H1);
  if (!(tx0 <= tx1 && ty0 <= ty1)) {
    // Nothing visible on any pixel, but still in view (densification counts
    // it): one pixel, which the alpha test then skips.
    tx0 = tx1 = std::clamp(std::floor(s->u), T(0), W1);
    ty0 = ty1 = std::clamp(std::floor(s->v), T(0), H1);
  }
  s->x0 = static_cast<int32_t>(tx0);
  s->x1 = static_cast<int32_t>(tx1);
  s->y0 = static_cast<int32_t>(ty0);
  s->y1 = static_cast<int32_t>(ty1);
}

// Chains the splat gradients sg (du, dv, dQ00, dQ01, dQ11, d_opacity,
// d_rgb[3]) of trainable Gaussian i back to its parameters.
template <typename T>
void BackpropGaussian(const GaussiansT<T>& g, size_t i, const RenderCamera<T>& cam,
                      const ProjectionConstants<T>& pc, int sh_degree, const T* sg,
                      GaussianGradients<T>* grads) {
  using Vec3 = Eigen::Matrix<T, 3, 1>;
  using Mat3 = Eigen::Matrix<T, 3, 3>;
  using Mat2 = Eigen::Matrix<T, 2, 2>;
  ProjectionState<T> st;
  if (!ComputeProjection(g, i, cam, pc, sh_degree, &st)) return;
  const size_t k = i - g.num_fixed;
  const T x = st.t_c.x(), y = st.t_c.y(), z = st.t_c.z();
  const T fx = cam.fx, fy = cam.fy;
  // Conic -> Sigma2 (dilation is a constant).
  Mat2 GQ;
  GQ << sg[2], T(0.5) * sg[3], T(0.5) * sg[3], sg[4];
  const Mat2 dSigma2 = -st.Q * GQ * st.Q;
  // Sigma2 -> Sigma_c and J.
  const Mat3 dSigma_c = st.J.transpose() * dSigma2 * st.J;
  const Eigen::Matrix<T, 2, 3> dJ = T(2) * dSigma2 * st.J * st.Sigma_c;
  // Mean and J -> t_c.
  Vec3 dt(fx / z * sg[0], fy / z * sg[1], -(fx * x * sg[0] + fy * y * sg[1]) / (z * z));
  const T z2 = z * z, z3 = z2 * z;
  if (!st.clamp_x) {
    dt.x() += -fx / z2 * dJ(0, 2);
  } else {
    dt.z() += -fx * st.tx / z3 * dJ(0, 2);
  }
  if (!st.clamp_y) {
    dt.y() += -fy / z2 * dJ(1, 2);
  } else {
    dt.z() += -fy * st.ty / z3 * dJ(1, 2);
  }
  dt.z() += -fx / z2 * dJ(0, 0) - fy / z2 * dJ(1, 1) + T(2) * fx * st.tx / z3 * dJ(0, 2) +
            T(2) * fy * st.ty / z3 * dJ(1, 2);
  Vec3 dmu = cam.rotation.transpose() * dt;
  // Sigma = M M^T, M = Rq diag(s).
  const Mat3 dSigma = cam.rotation.transpose() * dSigma_c * cam.rotation;
  const Mat3 dM = (dSigma + dSigma.transpose()) * st.M;
  for (int j = 0; j < 3; ++j) {
    T ds = T(0);
    for (int r = 0; r < 3; ++r) ds += st.Rq(r, j) * dM(r, j);
    grads->log_scale[3 * k + j] += st.scale[j] * ds;
  }
  const Mat3 G = dM * st.scale.asDiagonal();
  const T w = st.qhat[0], qx = st.qhat[1], qy = st.qhat[2], qz = st.qhat[3];
  Eigen::Matrix<T, 4, 1> dqhat;
  dqhat[0] =
      T(2) * (qx * (G(2, 1) - G(1, 2)) + qy * (G(0, 2) - G(2, 0)) + qz * (G(1, 0) - G(0, 1)));
  dqhat[1] = T(2) * (T(-2) * qx * (G(1, 1) + G(2, 2)) + qy * (G(1, 0) + G(0, 1)) +
                     qz * (G(2, 0) + G(0, 2)) + w * (G(2, 1) - G(1, 2)));
  dqhat[2] = T(2) * (qx * (G(1, 0) + G(0, 1)) - T(2) * qy * (G(0, 0) + G(2, 2)) +
                     qz * (G(2, 1) + G(1, 2)) + w * (G(0, 2) - G(2, 0)));
  dqhat[3] = T(2) * (qx * (G(2, 0) + G(0, 2)) + qy * (G(2, 1) + G(1, 2)) -
                     T(2) * qz * (G(0, 0) + G(1, 1)) + w * (G(1, 0) - G(0, 1)));
  const Eigen::Matrix<T, 4, 1> dq = (dqhat - st.qhat * st.qhat.dot(dqhat)) / st.qnorm;
  for (int j = 0; j < 4; ++j) grads->quat[4 * k + j] += dq[j];
  // Opacity.
  const T o = T(1) / (T(1) + std::exp(-g.opacity_logit[i]));
  grads->opacity_logit[k] += o * (T(1) - o) * sg[5];
  // SH; the direction term feeds back into the mean.
  const int stride = g.sh_stride();
  const T* f = &g.sh[static_cast<size_t>(stride) * i];
  T* df = &grads->sh[static_cast<size_t>(stride) * k];
  Vec3 ddir = Vec3::Zero();
  for (int ch = 0; ch < 3; ++ch) {
    const T dc = st.raw_rgb[ch] < T(0) ? T(0) : sg[6 + ch];
    df[ch] += T(kShC0) * dc;
    if (sh_degree >= 1 && g.sh_degree >= 1) {
      df[3 + ch] += -T(kShC1) * st.dir.y() * dc;
      df[6 + ch] += T(kShC1) * st.dir.z() * dc;
      df[9 + ch] += -T(kShC1) * st.dir.x() * dc;
      ddir.x() += -T(kShC1) * f[9 + ch] * dc;
      ddir.y() += -T(kShC1) * f[3 + ch] * dc;
      ddir.z() += T(kShC1) * f[6 + ch] * dc;
    }
  }
  if (st.dir_norm > T(0)) dmu += (ddir - st.dir * st.dir.dot(ddir)) / st.dir_norm;
  for (int j = 0; j < 3; ++j) grads->mean[3 * k + j] += dmu[j];
}

// Projection + depth sort + tile binning (the first half of RenderForward).
template <typename T>
void ProjectAndBin(const GaussiansT<T>& g, const RenderCamera<T>& cam,
                   const RenderSettings& settings, RenderResult<T>* r);

}  // namespace densesfm
