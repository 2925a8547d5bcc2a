#include "densesfm/splatting/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <omp.h>

#include "densesfm/splatting/projection.h"
#include "densesfm/splatting/raster_kernels.h"

namespace densesfm {
namespace {

template <typename T>
RenderCamera<T> TestCamera(int w, int h, T f) {
  RenderCamera<T> cam;
  cam.width = w;
  cam.height = h;
  cam.fx = f;
  cam.fy = T(1.1) * f;
  cam.cx = T(0.47) * w;
  cam.cy = T(0.53) * h;
  cam.rotation =
      Eigen::AngleAxis<T>(T(0.1), Eigen::Matrix<T, 3, 1>(T(0.3), T(1), T(0.2)).normalized())
          .toRotationMatrix();
  cam.translation = Eigen::Matrix<T, 3, 1>(T(0.1), T(-0.05), T(0.2));
  return cam;
}

// Random Gaussians in front of TestCamera: num_fixed SfM-like ones first.
GaussiansT<double> RandomGaussians(int num_fixed, int num_trainable, int sh_degree, double spread,
                                   double scale_lo, double scale_hi, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  GaussiansT<double> g;
  g.sh_degree = sh_degree;
  const RenderCamera<double> cam = TestCamera<double>(32, 32, 40.0);
  for (int i = 0; i < num_fixed + num_trainable; ++i) {
    const double depth = 2.0 + 2.0 * u01(rng);
    const Eigen::Vector3d cam_point((u01(rng) - 0.5) * spread * depth,
                                    (u01(rng) - 0.5) * spread * depth, depth);
    const Eigen::Vector3d world = cam.rotation.transpose() * (cam_point - cam.translation);
    double ls[3], q[4];
    for (double& s : ls) s = std::log(scale_lo + (scale_hi - scale_lo) * u01(rng));
    if (i < num_fixed) {
      ls[1] = ls[2] = ls[0];
      q[0] = 1;
      q[1] = q[2] = q[3] = 0;
    } else {
      for (double& v : q) v = u01(rng) - 0.5;
      q[0] += 1.0;
    }
    std::vector<double> sh(static_cast<size_t>(g.sh_stride()));
    for (double& v : sh) v = (u01(rng) - 0.5) * 1.5;
    g.Append(world.data(), ls, q, Logit(0.2 + 0.75 * u01(rng)), sh.data());
  }
  g.num_fixed = static_cast<size_t>(num_fixed);
  return g;
}

// Independent per-pixel reference: its own projection (Eigen quaternions, no
// tiles), all Gaussians sorted globally by depth.
std::vector<double> ReferenceRender(const GaussiansT<double>& g, const RenderCamera<double>& cam,
                                    int sh_degree, const double bg[3]) {
  struct P {
    double depth, u, v, r;
    Eigen::Matrix2d Q;
    double o;
    Eigen::Vector3d rgb;
    size_t id;
  };
  std::vector<P> ps;
  const Eigen::Vector3d center = -cam.rotation.transpose() * cam.translation;
  for (size_t i = 0; i < g.size(); ++i) {
    const Eigen::Vector3d mu(g.mean[3 * i], g.mean[3 * i + 1], g.mean[3 * i + 2]);
    const Eigen::Vector3d tc = cam.rotation * mu + cam.translation;
    Eigen::Quaterniond q(g.quat[4 * i], g.quat[4 * i + 1], g.quat[4 * i + 2], g.quat[4 * i + 3]);
    q.normalize();
    const Eigen::Vector3d s(std::exp(g.log_scale[3 * i]), std::exp(g.log_scale[3 * i + 1]),
                            std::exp(g.log_scale[3 * i + 2]));
    const Eigen::Matrix3d cov =
        q.toRotationMatrix() * s.cwiseAbs2().asDiagonal() * q.toRotationMatrix().transpose();
    Eigen::Matrix<double, 2, 3> J;
    J << cam.fx / tc.z(), 0, -cam.fx * tc.x() / (tc.z() * tc.z()), 0, cam.fy / tc.z(),
        -cam.fy * tc.y() / (tc.z() * tc.z());
    Eigen::Matrix2d cov2 = J * cam.rotation * cov * cam.rotation.transpose() * J.transpose();
    cov2 += 0.3 * Eigen::Matrix2d::Identity();
    // graphdeco's radius: the larger eigenvalue with the discriminant floored at 0.1.
    const double mid = 0.5 * cov2.trace();
    const double lambda = mid + std::sqrt(std::max(0.1, mid * mid - cov2.determinant()));
    P p;
    p.depth = tc.z();
    p.u = cam.fx * tc.x() / tc.z() + cam.cx;
    p.v = cam.fy * tc.y() / tc.z() + cam.cy;
    p.r = std::ceil(3.0 * std::sqrt(lambda));
    p.Q = cov2.inverse();
    p.o = i < g.num_fixed ? 1.0 : Sigmoid(g.opacity_logit[i]);
    const Eigen::Vector3d d = (mu - center).normalized();
    for (int c = 0; c < 3; ++c) {
      const double* f = &g.sh[g.sh_stride() * i];
      double value = kShC0 * f[c] + 0.5;
      if (sh_degree >= 1) {
        value += kShC1 * (-d.y() * f[3 + c] + d.z() * f[6 + c] - d.x() * f[9 + c]);
      }
      p.rgb[c] = std::max(0.0, value);
    }
    p.id = i;
    ps.push_back(p);
  }
  std::sort(ps.begin(), ps.end(), [](const P& a, const P& b) {
    return a.depth < b.depth || (a.depth == b.depth && a.id < b.id);
  });
  std::vector<double> image(3 * cam.width * cam.height);
  for (int y = 0; y < cam.height; ++y) {
    for (int x = 0; x < cam.width; ++x) {
      double T = 1.0;
      Eigen::Vector3d C = Eigen::Vector3d::Zero();
      for (const P& p : ps) {
        const Eigen::Vector2d d(p.u - (x + 0.5), p.v - (y + 0.5));
        if (std::abs(d.x()) > p.r || std::abs(d.y()) > p.r) continue;
        const double power = -0.5 * d.dot(p.Q * d);
        if (power > 0) continue;
        const double alpha = std::min(0.99, p.o * std::exp(power));
        if (alpha < 1.0 / 255.0) continue;
        if (T * (1 - alpha) < 1e-4) break;
        C += alpha * T * p.rgb;
        T *= 1 - alpha;
      }
      for (int c = 0; c < 3; ++c) image[3 * (y * cam.width + x) + c] = C[c] + T * bg[c];
    }
  }
  return image;
}

TEST(Rasterizer, ForwardMatchesBruteForceReference) {
  for (int sh_degree : {0, 1}) {
    // Many overlapping Gaussians (some large and opaque) so that early
    // termination and tile borders are exercised.
    const GaussiansT<double> g =
        RandomGaussians(40, 160, sh_degree, 0.9, 0.01, 0.25, 7 + sh_degree);
    const RenderCamera<double> cam = TestCamera<double>(45, 37, 40.0);
    RenderSettings settings;
    settings.sh_degree = sh_degree;
    settings.background[0] = 0.2f;
    settings.background[1] = 0.5f;
    settings.background[2] = 0.9f;
    const double bg[3] = {0.2f, 0.5f, 0.9f};  // What the float settings hold.
    const std::vector<double> ref = ReferenceRender(g, cam, sh_degree, bg);
    RenderResult<double> rd;
    RenderForward(g, cam, settings, &rd);
    ASSERT_EQ(rd.color.size(), ref.size());
    double max_err = 0.0;
    for (size_t i = 0; i < ref.size(); ++i)
      max_err = std::max(max_err, std::abs(rd.color[i] - ref[i]));
    EXPECT_LT(max_err, 1e-9) << "double tiled renderer vs reference";
    // Float path (AVX2 when available, then forced scalar).
    const Gaussians gf = g.Cast<float>();
    const RenderCamera<float> camf = TestCamera<float>(45, 37, 40.0f);
    for (bool simd : {true, false}) {
      settings.use_simd = simd;
      RenderResult<float> rf;
      RenderForward(gf, camf, settings, &rf);
      double err = 0.0;
      for (size_t i = 0; i < ref.size(); ++i) err = std::max(err, std::abs(rf.color[i] - ref[i]));
      EXPECT_LT(err, 2e-4) << "float renderer, simd=" << simd;
    }
    // The image is not trivially background.
    double spread = 0.0;
    for (size_t i = 0; i < ref.size(); ++i) spread = std::max(spread, std::abs(ref[i] - bg[i % 3]));
    EXPECT_GT(spread, 0.3);
  }
}

// The forward stops before the covariance for Gaussians whose 3-sigma square
// provably misses the image, and takes Sigma2 = s^2 J J^T for isotropic ones.
// Against the full projection (ComputeProjection, as the backward uses it)
// with the exact in-view test: the same Gaussians are drawn, with the same
// conics. Spread 3 puts most of them off-screen, many in the Jacobian clamp.
TEST(Rasterizer, EarlyCullAndIsotropicPathMatchTheFullProjection) {
  for (const double scale_hi : {0.05, 0.6}) {
    const GaussiansT<double> g = RandomGaussians(300, 300, 1, 3.0, 0.005, scale_hi, 11);
    const RenderCamera<double> cam = TestCamera<double>(45, 37, 40.0);
    RenderSettings settings;
    settings.sh_degree = 1;
    RenderResult<double> r;
    RenderForward(g, cam, settings, &r);
    const ProjectionConstants<double> pc = MakeProjectionConstants(cam, settings);
    int in_view = 0, off_view = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      ProjectionState<double> st;
      bool expect_drawn = ComputeProjection(g, i, cam, pc, 1, &st);
      if (expect_drawn) {
        const double u = cam.fx * st.t_c.x() / st.t_c.z() + cam.cx;
        const double v = cam.fy * st.t_c.y() / st.t_c.z() + cam.cy;
        const double mid = 0.5 * (st.Sigma2(0, 0) + st.Sigma2(1, 1));
        const double rad =
            std::ceil(3.0 * std::sqrt(mid + std::sqrt(std::max(0.1, mid * mid - st.det))));
        expect_drawn = std::floor(u + rad - 0.5) >= 0 && std::floor(v + rad - 0.5) >= 0 &&
                       std::ceil(u - rad - 0.5) <= cam.width - 1 &&
                       std::ceil(v - rad - 0.5) <= cam.height - 1;
      }
      const Splat<double>& s = r.splats[i];
      ASSERT_EQ(s.x0 <= s.x1, expect_drawn) << "Gaussian " << i << ", scale_hi " << scale_hi;
      (expect_drawn ? in_view : off_view) += 1;
      if (!expect_drawn) continue;
      EXPECT_NEAR(s.conic[0], st.Q(0, 0), 1e-9 * std::abs(st.Q(0, 0)));
      EXPECT_NEAR(s.conic[1], st.Q(0, 1), 1e-9 * std::abs(st.Q(0, 0)));
      EXPECT_NEAR(s.conic[2], st.Q(1, 1), 1e-9 * std::abs(st.Q(1, 1)));
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(s.rgb[c], std::max(0.0, st.raw_rgb[c]), 1e-12);
    }
    EXPECT_GT(in_view, 50);
    EXPECT_GT(off_view, 200);
  }
}

// Linear loss sum(w * color): d_color = w. Compares every parameter group with
// central differences in double.
void CheckGradients(const GaussiansT<double>& g0, const RenderCamera<double>& cam, int sh_degree) {
  RenderSettings settings;
  settings.sh_degree = sh_degree;
  settings.background[0] = 0.3f;
  settings.background[1] = 0.1f;
  settings.background[2] = 0.7f;
  settings.deterministic = true;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<double> w(3 * cam.width * cam.height);
  for (double& v : w) v = u(rng);
  auto loss = [&](const GaussiansT<double>& g) {
    RenderResult<double> r;
    RenderForward(g, cam, settings, &r);
    return std::inner_product(r.color.begin(), r.color.end(), w.begin(), 0.0);
  };
  RenderResult<double> r;
  RenderForward(g0, cam, settings, &r);
  GaussianGradients<double> grads;
  grads.Resize(g0);
  RenderBackward(g0, cam, settings, r, w, &grads);
  struct Group {
    const char* name;
    std::vector<double> GaussiansT<double>::*param;
    std::vector<double> GaussianGradients<double>::*grad;
    int stride;
  };
  const Group groups[] = {
      {"mean", &GaussiansT<double>::mean, &GaussianGradients<double>::mean, 3},
      {"log_scale", &GaussiansT<double>::log_scale, &GaussianGradients<double>::log_scale, 3},
      {"quat", &GaussiansT<double>::quat, &GaussianGradients<double>::quat, 4},
      {"opacity", &GaussiansT<double>::opacity_logit, &GaussianGradients<double>::opacity_logit, 1},
      {"sh", &GaussiansT<double>::sh, &GaussianGradients<double>::sh, g0.sh_stride()},
  };
  const double h = 1e-6;
  for (const Group& group : groups) {
    double max_abs = 0.0;
    for (size_t i = g0.num_fixed; i < g0.size(); ++i) {
      for (int j = 0; j < group.stride; ++j) {
        const size_t idx = i * group.stride + j;
        GaussiansT<double> gp = g0, gm = g0;
        (gp.*group.param)[idx] += h;
        (gm.*group.param)[idx] -= h;
        const double fd = (loss(gp) - loss(gm)) / (2 * h);
        const double an = (grads.*group.grad)[(i - g0.num_fixed) * group.stride + j];
        max_abs = std::max(max_abs, std::abs(an));
        EXPECT_NEAR(an, fd, 1e-5 + 1e-4 * std::abs(fd))
            << group.name << " gaussian " << i << " component " << j;
      }
    }
    EXPECT_GT(max_abs, 1e-3) << group.name << " gradients are all ~0: test is vacuous";
  }
}

TEST(Rasterizer, GradientsMatchFiniteDifferences) {
  const RenderCamera<double> cam = TestCamera<double>(32, 32, 40.0);
  for (int sh_degree : {0, 1}) {
    const GaussiansT<double> g = RandomGaussians(2, 6, sh_degree, 0.6, 0.05, 0.3, 11 + sh_degree);
    CheckGradients(g, cam, sh_degree);
  }
}

TEST(Rasterizer, GradientsOutsideJacobianClamp) {
  // A wide Gaussian centred far outside the view: the clamped branch of J.
  RenderCamera<double> cam = TestCamera<double>(32, 32, 40.0);
  GaussiansT<double> g;
  const Eigen::Vector3d cam_point(3.2, -2.9, 2.0);  // x/z = 1.6 > limit ~0.55
  const Eigen::Vector3d world = cam.rotation.transpose() * (cam_point - cam.translation);
  const double ls[3] = {std::log(1.5), std::log(1.1), std::log(0.9)};
  const double q[4] = {0.9, 0.2, -0.3, 0.1};
  const double sh[3] = {0.4, -0.2, 0.8};
  g.Append(world.data(), ls, q, Logit(0.7), sh);
  CheckGradients(g, cam, 0);
}

TEST(Rasterizer, FixedGaussiansAreOpaqueAndGetNoGradients) {
  GaussiansT<double> g = RandomGaussians(3, 0, 0, 0.3, 0.05, 0.05, 5);
  g.opacity_logit.assign(3, -10.0);  // Ignored: fixed Gaussians have opacity 1.
  const RenderCamera<double> cam = TestCamera<double>(32, 32, 40.0);
  RenderResult<double> r;
  RenderForward(g, cam, RenderSettings{}, &r);
  for (int i = 0; i < 3; ++i) {
    EXPECT_DOUBLE_EQ(r.splats[i].opacity, 1.0);
  }
  EXPECT_LT(*std::min_element(r.final_T.begin(), r.final_T.end()), 0.02);
  GaussianGradients<double> grads;
  grads.Resize(g);
  EXPECT_TRUE(grads.mean.empty());
  RenderBackward(g, cam, RenderSettings{}, r, std::vector<double>(r.color.size(), 1.0), &grads);
}

// The tight-culling bounds never drop a pixel whose alpha reaches 1/255:
// random anisotropic splats of every opacity, every pixel of a large box.
TEST(Rasterizer, AlphaSupportContainsEveryContributingPixel) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  int contributing = 0, skipped_by_bounds = 0;
  for (int trial = 0; trial < 400; ++trial) {
    Splat<float> s{};
    s.u = 20.0f + 10.0f * u(rng);
    s.v = 20.0f + 10.0f * u(rng);
    // Covariance from random axes (0.3 to 8 px) and angle; conic = inverse.
    const float sa = 0.3f + 7.7f * u(rng), sb = 0.3f + 7.7f * u(rng), th = 3.2f * u(rng);
    const float c = std::cos(th), sn = std::sin(th);
    const float xx = c * c * sa * sa + sn * sn * sb * sb, yy = sn * sn * sa * sa + c * c * sb * sb;
    const float xy = c * sn * (sa * sa - sb * sb);
    const float det = xx * yy - xy * xy;
    s.conic[0] = yy / det;
    s.conic[1] = -xy / det;
    s.conic[2] = xx / det;
    s.opacity = trial % 10 == 0 ? 0.003f : u(rng);
    raster_internal::SetAlphaSupport(&s);
    const raster_internal::AlphaSupport<float> support(s);
    int y_lo = 0, y_hi = 60;
    const bool rows = support.Visible() && support.Rows(s, &y_lo, &y_hi);
    for (int y = 0; y <= 60; ++y) {
      int x_lo = 0, x_hi = 60;
      const bool row_ok = rows && y >= y_lo && y <= y_hi && support.Columns(s, y, &x_lo, &x_hi);
      for (int x = 0; x <= 60; ++x) {
        float dx, dy;
        const float power = raster_internal::Power(s, x, y, &dx, &dy);
        const float alpha = std::min(0.99f, s.opacity * std::exp(power));
        const bool inside = row_ok && x >= x_lo && x <= x_hi;
        if (power <= 0 && alpha >= static_cast<float>(raster_internal::kMinAlpha)) {
          ++contributing;
          EXPECT_TRUE(inside) << "trial " << trial << " pixel " << x << "," << y;
        } else if (!inside) {
          ++skipped_by_bounds;
        }
      }
    }
  }
  EXPECT_GT(contributing, 10000);
  EXPECT_GT(skipped_by_bounds, 100000);  // The bounds do cull.
}

// Float backward: the AVX2 kernel against the scalar one, and bit-identical
// gradients for 1 and 2 threads.
TEST(Rasterizer, FloatBackwardSimdMatchesScalarAndIsThreadIndependent) {
  const GaussiansT<double> gd = RandomGaussians(30, 170, 1, 0.9, 0.01, 0.25, 21);
  const Gaussians g = gd.Cast<float>();
  const RenderCamera<float> cam = TestCamera<float>(45, 37, 40.0f);
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<float> w(3 * 45 * 37);
  for (float& v : w) v = u(rng);
  auto run = [&](bool simd, int threads) {
    const int saved = omp_get_max_threads();
    const size_t saved_work = raster_internal::MinParallelWork();
    raster_internal::MinParallelWork() = 1;
    omp_set_num_threads(threads);
    RenderSettings settings;
    settings.sh_degree = 1;
    settings.background[1] = 0.4f;
    settings.use_simd = simd;
    RenderResult<float> r;
    RenderForward(g, cam, settings, &r);
    GaussianGradients<float> grads;
    grads.Resize(g);
    RenderBackward(g, cam, settings, r, w, &grads);
    omp_set_num_threads(saved);
    raster_internal::MinParallelWork() = saved_work;
    return grads;
  };
  const GaussianGradients<float> scalar = run(false, 1), simd = run(true, 1);
  const GaussianGradients<float> simd2 = run(true, 2), scalar2 = run(false, 2);
  for (auto member : {&GaussianGradients<float>::mean, &GaussianGradients<float>::log_scale,
                      &GaussianGradients<float>::quat, &GaussianGradients<float>::opacity_logit,
                      &GaussianGradients<float>::sh}) {
    const std::vector<float>& a = scalar.*member;
    const std::vector<float>& b = simd.*member;
    double max_abs = 0, max_err = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      max_abs = std::max(max_abs, static_cast<double>(std::abs(a[i])));
      max_err = std::max(max_err, static_cast<double>(std::abs(a[i] - b[i])));
    }
    EXPECT_GT(max_abs, 1e-2);
    EXPECT_LT(max_err, 2e-3 * max_abs + 1e-5);
    EXPECT_EQ(simd.*member, simd2.*member);
    EXPECT_EQ(scalar.*member, scalar2.*member);
  }
}

}  // namespace
}  // namespace densesfm
