#include "densesfm/refinement/kernel_matcher.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>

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

// Kernel of the release: exp((cos - 1) / T); inputs are unit vectors, so the
// Gram entries are the cosines.
void ApplyKernel(float inv_temperature, Eigen::MatrixXf* gram) {
  *gram = ((gram->array() - 1.0f) * inv_temperature).exp().matrix();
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
}

MultiViewKernelMatcher::MultiViewKernelMatcher(const KernelMatcherOptions& options)
    : options_(options) {
  options_.Check();
  const int half = options_.search_window / 2;
  query_offsets_ = GridOffsets(half, options_.query_stride);
  reference_offsets_ = GridOffsets(options_.reference_window / 2, 1);
  const double spacing = options_.AnchorSpacing();
  for (int j = 0; j < options_.num_anchors; ++j) {
    for (int i = 0; i < options_.num_anchors; ++i) {
      anchors_.emplace_back(-half + i * spacing, -half + j * spacing);
    }
  }
  const double sigma = options_.encoding_sigma > 0.0 ? options_.encoding_sigma : spacing;
  anchor_kernel_.resize(static_cast<Eigen::Index>(query_offsets_.size()),
                        static_cast<Eigen::Index>(anchors_.size()));
  for (size_t j = 0; j < query_offsets_.size(); ++j) {
    for (size_t a = 0; a < anchors_.size(); ++a) {
      const double d2 = (query_offsets_[j] - anchors_[a]).squaredNorm();
      anchor_kernel_(static_cast<Eigen::Index>(j), static_cast<Eigen::Index>(a)) =
          static_cast<float>(std::exp(-0.5 * d2 / (sigma * sigma)));
    }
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

  const float inv_temperature = static_cast<float>(1.0 / options_.kernel_temperature);
  const auto noise = static_cast<float>(options_.gp_noise);
  query_scores_.resize(queries.size());
  query_confidence_.resize(queries.size());
  Eigen::VectorXf total_confidence = Eigen::VectorXf::Zero(num_candidates);
  std::vector<bool> valid(queries.size(), false);
  Eigen::LLT<MatrixXf> llt;
  for (size_t q = 0; q < queries.size(); ++q) {
    const MatchView& query = queries[q];
    if (query.features == nullptr || query.features->empty() ||
        query.features->channels() != reference.features->channels() ||
        !query.features->Contains(query.xy.x(), query.xy.y())) {
      continue;
    }
    valid[q] = true;
    SamplePatch(query, query_offsets_, &query_features_);
    k_qq_.noalias() = query_features_.transpose() * query_features_;
    ApplyKernel(inv_temperature, &k_qq_);
    k_qq_.diagonal().array() += noise;
    llt.compute(k_qq_);
    k_qr_.noalias() = query_features_.transpose() * reference_features_;
    ApplyKernel(inv_temperature, &k_qr_);
    // var(r) = k(r, r) - |L^-1 k_Qr|^2 with k(r, r) = 1; then alpha = L^-T L^-1 k_Qr.
    llt.matrixL().solveInPlace(k_qr_);
    const Eigen::VectorXf variance =
        (1.0f - k_qr_.colwise().squaredNorm().array()).matrix().transpose();
    llt.matrixU().solveInPlace(k_qr_);
    MatrixXf& scores = query_scores_[q];
    scores.noalias() = anchor_kernel_.transpose() * k_qr_;
    const Eigen::VectorXf mass = k_qr_.colwise().sum().transpose();
    Eigen::VectorXf& confidence = query_confidence_[q];
    confidence.resize(num_candidates);
    for (Eigen::Index r = 0; r < num_candidates; ++r) {
      // Certainty of the match (low variance) times how concentrated the
      // posterior is (a flat or multi-modal posterior spreads its mass).
      const float peak = scores.col(r).maxCoeff();
      const float certainty = std::clamp(1.0f - variance(r), 0.0f, 1.0f);
      const float concentration =
          mass(r) > 1e-6f ? std::clamp(peak / mass(r), 0.0f, 1.0f) : 0.0f;
      confidence(r) = certainty * concentration;
    }
    total_confidence += confidence;
  }

  Eigen::Index best = 0;
  if (!fix_reference) total_confidence.maxCoeff(&best);
  result.reference_xy = reference.xy + candidates[static_cast<size_t>(best)];
  result.reference_score = total_confidence(best);

  const auto floor = static_cast<float>(options_.anchor_floor);
  for (size_t q = 0; q < queries.size(); ++q) {
    if (!valid[q]) continue;
    const auto column = query_scores_[q].col(best);
    const float peak = column.maxCoeff();
    if (!(peak > 0.0f)) continue;
    Eigen::Vector2d weighted_sum = Eigen::Vector2d::Zero();
    double weight_sum = 0.0;
    for (Eigen::Index a = 0; a < column.size(); ++a) {
      const float weight = column(a) - floor * peak;
      if (weight <= 0.0f) continue;
      weighted_sum += weight * anchors_[static_cast<size_t>(a)];
      weight_sum += weight;
    }
    result.query_xy[q] = queries[q].xy + weighted_sum / weight_sum;
    result.confidence[q] = query_confidence_[q](best);
  }
  return result;
}

}  // namespace densesfm
