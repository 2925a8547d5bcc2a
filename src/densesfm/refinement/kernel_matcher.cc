#include "densesfm/refinement/kernel_matcher.h"

#include <algorithm>
#include <cmath>

#include "densesfm/refinement/gp_solve.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

std::vector<Eigen::Vector2d> GridOffsets(int half, int stride) {
  std::vector<Eigen::Vector2d> offsets;
  for (int dy = -half; dy <= half; dy += stride) {
    for (int dx = -half; dx <= half; dx += stride) offsets.emplace_back(dx, dy);
  }
  return offsets;
}

}  // namespace

void KernelMatcherOptions::Check() const {
  DENSESFM_CHECK_OPTION("kernel matcher", search_window >= 3 && search_window % 2 == 1);
  DENSESFM_CHECK_OPTION("kernel matcher", search_window <= 63);
  DENSESFM_CHECK_OPTION("kernel matcher", reference_window >= 1 && reference_window % 2 == 1);
  DENSESFM_CHECK_OPTION("kernel matcher", reference_window <= 31);
  DENSESFM_CHECK_OPTION("kernel matcher", num_anchors >= 2 && num_anchors <= search_window);
  DENSESFM_CHECK_OPTION("kernel matcher", query_stride >= 1 && query_stride <= search_window / 2);
  DENSESFM_CHECK_OPTION("kernel matcher", kernel_temperature > 0.0);
  DENSESFM_CHECK_OPTION("kernel matcher", gp_noise > 0.0);
  DENSESFM_CHECK_OPTION("kernel matcher", encoding_sigma >= 0.0);
  DENSESFM_CHECK_OPTION("kernel matcher", anchor_floor >= 0.0 && anchor_floor < 1.0);
  DENSESFM_CHECK_OPTION("kernel matcher",
                        fine_window == 0 || (fine_window >= 3 && fine_window % 2 == 1));
  DENSESFM_CHECK_OPTION("kernel matcher", fine_window <= search_window);
  DENSESFM_CHECK_OPTION("kernel matcher",
                        fine_window == 0 || (fine_anchors >= 2 && fine_anchors <= fine_window));
}

namespace {

// n x C^2 inner products of the Gaussian coordinate encodings.
Eigen::MatrixXf EncodingKernel(const std::vector<Eigen::Vector2d>& pixels,
                               const std::vector<Eigen::Vector2d>& anchors, double sigma) {
  Eigen::MatrixXf kernel(static_cast<Eigen::Index>(pixels.size()),
                         static_cast<Eigen::Index>(anchors.size()));
  for (size_t j = 0; j < pixels.size(); ++j) {
    for (size_t a = 0; a < anchors.size(); ++a) {
      const double d2 = (pixels[j] - anchors[a]).squaredNorm();
      kernel(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(a)) =
          static_cast<float>(std::exp(-0.5 * d2 / (sigma * sigma)));
    }
  }
  return kernel;
}

std::vector<Eigen::Vector2d> AnchorGrid(int window, int count) {
  const double half = window / 2;
  const double spacing = static_cast<double>(window - 1) / static_cast<double>(count - 1);
  std::vector<Eigen::Vector2d> anchors;
  for (int j = 0; j < count; ++j) {
    for (int i = 0; i < count; ++i) anchors.emplace_back(-half + i * spacing, -half + j * spacing);
  }
  return anchors;
}

}  // namespace

MultiViewKernelMatcher::MultiViewKernelMatcher(const KernelMatcherOptions& options)
    : options_(options), use_avx2_(options.use_simd && gp::GpAvx2Available()) {
  options_.Check();
  const int half = options_.search_window / 2;
  query_offsets_ = GridOffsets(half, options_.query_stride);
  reference_offsets_ = GridOffsets(options_.reference_window / 2, 1);
  anchors_ = AnchorGrid(options_.search_window, options_.num_anchors);
  const double spacing = options_.AnchorSpacing();
  const double sigma = options_.encoding_sigma > 0.0 ? options_.encoding_sigma : spacing;
  anchor_kernel_ = EncodingKernel(query_offsets_, anchors_, sigma);
  if (options_.fine_window > 0) {
    fine_offsets_ = GridOffsets(options_.fine_window / 2, 1);
    fine_anchors_ = AnchorGrid(options_.fine_window, options_.fine_anchors);
    fine_anchor_kernel_ =
        EncodingKernel(fine_offsets_, fine_anchors_, options_.FineAnchorSpacing());
  }
}

void MultiViewKernelMatcher::SamplePatch(const MatchView& view,
                                         const std::vector<Eigen::Vector2d>& offsets,
                                         MatrixXf* features) const {
  const int channels = view.features->channels();
  features->resize(channels, static_cast<Eigen::Index>(offsets.size()));
  for (size_t k = 0; k < offsets.size(); ++k) {
    float* column = features->col(static_cast<Eigen::Index>(k)).data();
    view.features->Sample(view.xy.x() + offsets[k].x(), view.xy.y() + offsets[k].y(), column);
    // Bilinear interpolation shortens unit vectors; the kernel needs cosines.
    const float norm = features->col(static_cast<Eigen::Index>(k)).norm();
    if (norm > 1e-6f) features->col(static_cast<Eigen::Index>(k)) /= norm;
  }
}

void MultiViewKernelMatcher::SolveGp(const MatrixXf& train, const MatrixXf& test,
                                     const MatrixXf& anchor_kernel, MatrixXf* scores,
                                     VectorXf* variance, VectorXf* mass) {
  gp::GpInput input;
  input.train = train.data();
  input.test = test.data();
  input.anchor_kernel = anchor_kernel.data();
  input.channels = static_cast<int>(train.rows());
  input.num_train = static_cast<int>(train.cols());
  input.num_test = static_cast<int>(test.cols());
  input.num_anchors = static_cast<int>(anchor_kernel.cols());
  input.inv_temperature = static_cast<float>(1.0 / options_.kernel_temperature);
  input.noise = static_cast<float>(options_.gp_noise);
  scores->resize(anchor_kernel.cols(), test.cols());
  variance->resize(test.cols());
  mass->resize(test.cols());
  const gp::GpOutput output{scores->data(), variance->data(), mass->data()};
  if (use_avx2_) {
    gp::SolveGpAvx2(input, output);
  } else {
    gp::SolveGpPortable(input, output);
  }
}

bool MultiViewKernelMatcher::DecodeAnchors(const Eigen::Ref<const VectorXf>& scores,
                                           const std::vector<Eigen::Vector2d>& anchors,
                                           Eigen::Vector2d* offset) const {
  const float peak = scores.maxCoeff();
  if (!(peak > 0.0f)) return false;
  const auto floor = static_cast<float>(options_.anchor_floor);
  Eigen::Vector2d weighted_sum = Eigen::Vector2d::Zero();
  double weight_sum = 0.0;
  for (Eigen::Index a = 0; a < scores.size(); ++a) {
    const float weight = scores(a) - floor * peak;
    if (weight <= 0.0f) continue;
    weighted_sum += weight * anchors[static_cast<size_t>(a)];
    weight_sum += weight;
  }
  *offset = weighted_sum / weight_sum;
  return true;
}

namespace {

// Certainty of the match (low variance) times how concentrated the posterior
// is (a flat or multi-modal posterior spreads its mass).
float Confidence(float peak, float variance, float mass) {
  const float certainty = std::clamp(1.0f - variance, 0.0f, 1.0f);
  const float concentration = mass > 1e-6f ? std::clamp(peak / mass, 0.0f, 1.0f) : 0.0f;
  return certainty * concentration;
}

}  // namespace

MultiViewMatch MultiViewKernelMatcher::Match(const MatchView& reference,
                                             const std::vector<MatchView>& queries,
                                             bool fix_reference) {
  MultiViewMatch result;
  result.reference_xy = reference.xy;
  result.query_xy.reserve(queries.size());
  for (const MatchView& query : queries) result.query_xy.push_back(query.xy);
  result.confidence.assign(queries.size(), 0.0);
  if (reference.features == nullptr || reference.features->empty() ||
      !reference.features->Contains(reference.xy.x(), reference.xy.y())) {
    return result;
  }

  // With a fixed reference only the centre candidate is evaluated.
  const std::vector<Eigen::Vector2d> centre_only = {Eigen::Vector2d::Zero()};
  const std::vector<Eigen::Vector2d>& candidates = fix_reference ? centre_only : reference_offsets_;
  const auto num_candidates = static_cast<Eigen::Index>(candidates.size());
  SamplePatch(reference, candidates, &reference_features_);

  query_scores_.resize(queries.size());
  query_confidence_.resize(queries.size());
  Eigen::VectorXf total_confidence = Eigen::VectorXf::Zero(num_candidates);
  std::vector<bool> valid(queries.size(), false);
  for (size_t q = 0; q < queries.size(); ++q) {
    const MatchView& query = queries[q];
    if (query.features == nullptr || query.features->empty() ||
        query.features->channels() != reference.features->channels() ||
        !query.features->Contains(query.xy.x(), query.xy.y())) {
      continue;
    }
    valid[q] = true;
    SamplePatch(query, query_offsets_, &query_features_);
    MatrixXf& scores = query_scores_[q];
    SolveGp(query_features_, reference_features_, anchor_kernel_, &scores, &variance_, &mass_);
    Eigen::VectorXf& confidence = query_confidence_[q];
    confidence.resize(num_candidates);
    for (Eigen::Index r = 0; r < num_candidates; ++r) {
      confidence(r) = Confidence(scores.col(r).maxCoeff(), variance_(r), mass_(r));
    }
    total_confidence += confidence;
  }

  Eigen::Index best = 0;
  if (!fix_reference) total_confidence.maxCoeff(&best);
  result.reference_xy = reference.xy + candidates[static_cast<size_t>(best)];
  result.reference_score = total_confidence(best);

  const double half = options_.search_window / 2;
  if (options_.fine_window > 0) fine_reference_ = reference_features_.col(best);
  for (size_t q = 0; q < queries.size(); ++q) {
    if (!valid[q]) continue;
    Eigen::Vector2d offset;
    if (!DecodeAnchors(query_scores_[q].col(best), anchors_, &offset)) continue;
    double confidence = query_confidence_[q](best);
    if (options_.fine_window > 0) {
      const MatchView centre{queries[q].features, queries[q].xy + offset};
      SamplePatch(centre, fine_offsets_, &fine_features_);
      SolveGp(fine_features_, fine_reference_, fine_anchor_kernel_, &fine_scores_, &variance_,
              &mass_);
      Eigen::Vector2d fine_offset;
      if (DecodeAnchors(fine_scores_.col(0), fine_anchors_, &fine_offset)) offset += fine_offset;
    }
    // The result stays inside the search window.
    offset = offset.cwiseMax(-half).cwiseMin(half);
    result.query_xy[q] = queries[q].xy + offset;
    result.confidence[q] = confidence;
  }
  return result;
}

}  // namespace densesfm
