// Builds small TorchScript modules in C++ (no weights needed), loads them
// through --matcher torchscript:PATH and checks the post-processing exactly.

#include <cmath>

#include <gtest/gtest.h>
#include <torch/script.h>

#include "densesfm/matching/learned_matcher.h"
#include "densesfm/matching/match_images.h"
#include "densesfm/matching/sampling.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

// Non-symmetric: the point reflection x' = 0.2 - x, y' = -0.1 - y in
// normalised coordinates (its own inverse, so both calls agree), on the
// input grid; logits = normalised red channel + x.
constexpr const char* kReflection = R"(
def forward(self, a, b):
    h = a.size(2)
    w = a.size(3)
    xs = torch.linspace(-1.0 + 1.0 / w, 1.0 - 1.0 / w, w).view(1, w).expand(h, w)
    ys = torch.linspace(-1.0 + 1.0 / h, 1.0 - 1.0 / h, h).view(h, 1).expand(h, w)
    flow = torch.stack([0.2 - xs, -0.1 - ys], 0).unsqueeze(0)
    cert = a[:, 0:1, :, :] + xs.view(1, 1, h, w)
    return flow, cert
)";

// Symmetric: batch 2 = (A->B: x' = 0.8 x + 0.3, y' = 0.9 y; B->A: the
// inverse) on a half-resolution grid, plus a 2x2 coarse certainty.
constexpr const char* kAffineSymmetric = R"(
def forward(self, a, b):
    h = a.size(2) // 2
    w = a.size(3) // 2
    xs = torch.linspace(-1.0 + 1.0 / w, 1.0 - 1.0 / w, w).view(1, w).expand(h, w)
    ys = torch.linspace(-1.0 + 1.0 / h, 1.0 - 1.0 / h, h).view(h, 1).expand(h, w)
    ab = torch.stack([0.8 * xs + 0.3, 0.9 * ys], 0)
    ba = torch.stack([(xs - 0.3) / 0.8, ys / 0.9], 0)
    flow = torch.stack([ab, ba], 0)
    cert = torch.cat([a[:, 0:1, ::2, ::2], b[:, 0:1, ::2, ::2]], 0) + 3.0
    coarse = torch.tensor([[-4.0, 2.0], [0.0, -1.0]]).view(1, 1, 2, 2).expand(2, 1, 2, 2)
    return flow, cert, coarse
)";

std::filesystem::path SaveModule(const std::filesystem::path& dir, const std::string& name,
                                 const char* source, const std::string& sidecar) {
  torch::jit::Module m("m");
  m.define(source);
  const auto path = dir / name;
  m.save(path.string());
  WriteFileAtomically(path.string() + ".json", sidecar);
  return path;
}

float Sigmoid(double z) { return static_cast<float>(1.0 / (1.0 + std::exp(-z))); }

std::unique_ptr<DenseMatcher> Load(const std::filesystem::path& path) {
  MatchingOptions options;
  options.matcher = "torchscript:" + path.string();
  options.Check();
  return CreateDenseMatcher(options, nullptr, 2);
}

TEST(TorchMatcher, ReflectionModuleTwoCalls) {
  const auto dir = testing::MakeScratchDir();
  const auto path = SaveModule(dir, "reflect.pt", kReflection, R"({"width": 32, "height": 24})");
  const auto matcher = Load(path);
  EXPECT_FLOAT_EQ(matcher->SampleThreshold(), 0.05f);
  // Constant colours, so the resize to 32x24 keeps values exactly; red 200
  // in A, 40 in B (OpenCV's BGR order).
  const MatchImage a{"a", cv::Mat(48, 64, CV_8UC3, cv::Scalar(0, 0, 200)), cv::Size(640, 480)};
  const MatchImage b{"b", cv::Mat(60, 80, CV_8UC3, cv::Scalar(0, 0, 40)), cv::Size(800, 600)};
  const DenseWarp w = matcher->Match(a, b);
  ASSERT_TRUE(w.ok());
  ASSERT_EQ(w.grid_a, cv::Size(32, 24));
  ASSERT_EQ(w.grid_b, cv::Size(32, 24));
  const double red_a = (200 / 255.0 - 0.485) / 0.229, red_b = (40 / 255.0 - 0.485) / 0.229;
  int zeroed = 0;
  for (int j = 0; j < 24; ++j) {
    for (int i = 0; i < 32; ++i) {
      const double xn = -1 + (2 * i + 1) / 32.0, yn = -1 + (2 * j + 1) / 24.0;
      const double fx = 0.2 - xn, fy = -0.1 - yn;
      const bool out = std::abs(fx) > 1 || std::abs(fy) > 1;
      zeroed += out;
      const cv::Vec2f pab = w.warp_ab.at<cv::Vec2f>(j, i), pba = w.warp_ba.at<cv::Vec2f>(j, i);
      // Clamped, then corner-convention pixels of the other ORIGINAL image.
      EXPECT_NEAR(pab[0], 400 * (std::clamp(fx, -1.0, 1.0) + 1), 1e-3);
      EXPECT_NEAR(pab[1], 300 * (std::clamp(fy, -1.0, 1.0) + 1), 1e-3);
      EXPECT_NEAR(pba[0], 320 * (std::clamp(fx, -1.0, 1.0) + 1), 1e-3);
      EXPECT_NEAR(pba[1], 240 * (std::clamp(fy, -1.0, 1.0) + 1), 1e-3);
      EXPECT_NEAR(w.cert_ab.at<float>(j, i), out ? 0.f : Sigmoid(red_a + xn), 1e-5);
      EXPECT_NEAR(w.cert_ba.at<float>(j, i), out ? 0.f : Sigmoid(red_b + xn), 1e-5);
    }
  }
  EXPECT_GT(zeroed, 0);
}

TEST(TorchMatcher, SymmetricModuleWithAttenuationGivesExactMatches) {
  const auto dir = testing::MakeScratchDir();
  const auto path = SaveModule(dir, "affine.pt", kAffineSymmetric,
                               R"({"width": 40, "height": 24, "symmetric": true, "attenuation": 0.5,
                     "sample_threshold": 0.2})");
  const auto matcher = Load(path);
  EXPECT_FLOAT_EQ(matcher->SampleThreshold(), 0.2f);
  const MatchImage a{"a", cv::Mat(24, 40, CV_8UC3, cv::Scalar(0, 0, 255)), {}};
  const MatchImage b{"b", cv::Mat(24, 40, CV_8UC3, cv::Scalar(0, 0, 0)), {}};
  const DenseWarp w = matcher->Match(a, b);
  ASSERT_EQ(w.grid_a, cv::Size(20, 12));
  // The 2x2 coarse logits upsampled (align_corners=False) to 20x12.
  const cv::Mat coarse = (cv::Mat_<float>(2, 2) << -4.f, 2.f, 0.f, -1.f);
  const cv::Mat low = ResizeBilinearHalfPixel(coarse, cv::Size(20, 12));
  EXPECT_FLOAT_EQ(low.at<float>(0, 0), -4.f);
  EXPECT_FLOAT_EQ(low.at<float>(11, 19), -1.f);
  const double red_a = (1.0 - 0.485) / 0.229 + 3, red_b = -0.485 / 0.229 + 3;
  for (int j = 0; j < 12; ++j) {
    for (int i = 0; i < 20; ++i) {
      const double xn = -1 + (2 * i + 1) / 20.0, yn = -1 + (2 * j + 1) / 12.0;
      const double l = low.at<float>(j, i), att = l < 0 ? -0.5 * l : 0.0;
      const double fab = 0.8 * xn + 0.3, fba = (xn - 0.3) / 0.8;
      const cv::Vec2f pab = w.warp_ab.at<cv::Vec2f>(j, i);
      EXPECT_NEAR(pab[0], 20 * (std::clamp(fab, -1.0, 1.0) + 1), 1e-4);
      EXPECT_NEAR(pab[1], 12 * (0.9 * yn + 1), 1e-4);
      EXPECT_NEAR(w.cert_ab.at<float>(j, i), std::abs(fab) > 1 ? 0.f : Sigmoid(red_a + att), 1e-5);
      const bool out_ba = std::abs(fba) > 1 || std::abs(yn / 0.9) > 1;
      EXPECT_NEAR(w.cert_ba.at<float>(j, i), out_ba ? 0.f : Sigmoid(red_b + att), 1e-5);
      const cv::Vec2f pba = w.warp_ba.at<cv::Vec2f>(j, i);
      EXPECT_NEAR(pba[0], 20 * (std::clamp(fba, -1.0, 1.0) + 1), 1e-4);
      EXPECT_NEAR(pba[1], 12 * (std::clamp(yn / 0.9, -1.0, 1.0) + 1), 1e-4);
    }
  }
  // Through our sampling: every verified match obeys the affine map exactly.
  MatchingOptions options;
  const auto matches =
      SampleMatches(w, MakeSamplingOptions(options, w, matcher->SampleThreshold()));
  ASSERT_GT(matches.size(), 10u);
  for (const PointMatch& m : matches) {
    EXPECT_NEAR(m.xb, 20 * (0.8 * (m.xa / 20 - 1) + 0.3 + 1), 1e-3);
    EXPECT_NEAR(m.yb, 12 * (0.9 * (m.ya / 12 - 1) + 1), 1e-3);
  }
}

TEST(TorchMatcher, BadModulesAreClearErrors) {
  const auto dir = testing::MakeScratchDir();
  EXPECT_THROW(Load(dir / "missing.pt"), Error);  // No sidecar.
  WriteFileAtomically(dir / "junk.pt", "not a zip");
  WriteFileAtomically(dir / "junk.pt.json", R"({"width": 32, "height": 24})");
  EXPECT_THROW(Load(dir / "junk.pt"), Error);
  // Wrong output shape: flow with 3 channels.
  const auto path = SaveModule(dir, "bad.pt", R"(
def forward(self, a, b):
    return torch.zeros(1, 3, 4, 4), torch.zeros(1, 1, 4, 4)
)",
                               R"({"width": 32, "height": 24})");
  const auto matcher = Load(path);
  const MatchImage a{"a", cv::Mat(24, 32, CV_8UC3, cv::Scalar(1, 2, 3)), {}};
  try {
    matcher->Match(a, a);
    ADD_FAILURE() << "accepted a 3-channel flow";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("flow must have shape"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace densesfm
