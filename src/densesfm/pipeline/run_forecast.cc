#include "densesfm/pipeline/run_forecast.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include <fmt/format.h>

#include "densesfm/util/progress.h"

namespace densesfm {
namespace {

// Rates on 2 cores, from the default runs of the shared scenes and the dino
// hemisphere subsets (docs/BENCHMARKS.md, "Scale").
constexpr double kSecondsPerPair = 0.5;                  // EpiPM at <= 840 px.
constexpr double kSecondsPerMatch = 2e-6;                // Raw-match tracks.
constexpr double kSecondsPerTriangulatedPoint = 7e-5;    // Triangulation and BA rounds.
constexpr double kSecondsPerMappedMatch = 3.8e-4;        // COLMAP (one thread), <= 20 images.
constexpr double kMapperImageExponent = 0.4;             // Its rate grows with the images.
constexpr double kQuantizedPerMatch = 0.6;               // One-to-one quantized matches.
constexpr double kSecondsPerGaussianIteration = 3.6e-7;  // Splatting training.
constexpr double kGaussiansPerPoint = 1.25;              // SfM points plus trained ones.
constexpr double kVisibilitySecondsPerImage = 0.2;
constexpr double kVisibilitySecondsPerImagePoint = 1.4e-6;  // Rendering and new observations.
constexpr double kSecondsPerObservation = 1.8e-5;        // Refinement iteration with BA.
// Before the model exists: points per match of the initial triangulation,
// and the mean track length extension reaches (capped by the views).
constexpr double kPointsPerMatch = 0.6;
constexpr double kExtendedTrackLengthPerImage = 0.7;
constexpr double kMaxExtendedTrackLength = 20.0;
constexpr double kMatchesPerPair = 3000.0;

// Stages that use every core scale with the thread count; COLMAP's mapper
// runs on one.
double CoreScale(const RunWork& work) { return 2.0 / std::max(1, work.threads); }

double ExpectedMatches(const RunWork& work) {
  return work.matches > 0 ? static_cast<double>(work.matches)
                          : kMatchesPerPair * static_cast<double>(work.pairs);
}

double ExpectedPoints(const RunWork& work) {
  if (work.points > 0) return static_cast<double>(work.points);
  const double points = kPointsPerMatch * ExpectedMatches(work);
  return work.max_points > 0 ? std::min(points, static_cast<double>(work.max_points)) : points;
}

// COLMAP's mapper: its global bundle adjustments grow with the model, so the
// time per match grows with the images.
double MapperSeconds(const RunWork& work) {
  double mapped = kQuantizedPerMatch * ExpectedMatches(work);
  if (work.max_mapping_matches > 0) {
    mapped = std::min(mapped, static_cast<double>(work.max_mapping_matches));
  }
  const double images = std::max(1.0, static_cast<double>(work.images) / 20.0);
  return kSecondsPerMappedMatch * std::pow(images, kMapperImageExponent) * mapped;
}

// Observations a refinement stage starts from: the model's, once it exists,
// else the expected extended track length times the points.
double ExpectedRefinementObservations(const RunWork& work) {
  if (work.refinement_observations > 0) return static_cast<double>(work.refinement_observations);
  const double length = std::min(kMaxExtendedTrackLength,
                                 kExtendedTrackLengthPerImage * static_cast<double>(work.images));
  return std::max(2.0, length) * ExpectedPoints(work);
}

}  // namespace

RunForecast::RunForecast(std::vector<std::string> stages) : stages_(std::move(stages)) {}

double RunForecast::StageSeconds(const std::string& stage, const RunWork& work) {
  if (stage == "matches") return kSecondsPerPair * static_cast<double>(work.pairs) * CoreScale(work);
  if (stage == "initial") {
    const double triangulation = kSecondsPerMatch * ExpectedMatches(work) +
                                 kSecondsPerTriangulatedPoint * ExpectedPoints(work);
    return triangulation * CoreScale(work) + MapperSeconds(work);
  }
  if (stage == "extended") {
    const double points = ExpectedPoints(work);
    const double per_image = kVisibilitySecondsPerImage + kVisibilitySecondsPerImagePoint * points;
    return (kSecondsPerGaussianIteration * work.splatting_iterations * kGaussiansPerPoint * points +
            per_image * static_cast<double>(work.images)) *
           CoreScale(work);
  }
  if (stage.rfind("refined-", 0) == 0) {
    return kSecondsPerObservation * ExpectedRefinementObservations(work) * CoreScale(work);
  }
  return 0.0;
}

void RunForecast::Finished(const std::string& stage, double seconds, bool resumed) {
  if (resumed) {
    finished_[stage] = 0.0;
    return;
  }
  forecast_at_end_[stage] = StageSeconds(stage, work_);
  finished_[stage] = seconds;
}

// Stages of one kind do the same work at the same rates: refined-2 is
// scaled by how refined-1 compared with its forecast. Different kinds are
// not, since their forecasts err for different reasons (most matching pairs
// of a texture-poor set fail in a second, and say nothing of the mapper).
double RunForecast::Calibration(const std::string& stage) const {
  const auto kind = [](const std::string& name) { return name.substr(0, name.find('-')); };
  double taken = 0.0, forecast = 0.0;
  for (const auto& [finished, expected] : forecast_at_end_) {
    if (kind(finished) != kind(stage)) continue;
    taken += finished_.at(finished);
    forecast += expected;
  }
  if (forecast <= 0.0 || taken <= 0.0) return 1.0;
  return std::clamp(taken / forecast, 0.25, 4.0);
}

std::vector<StageForecast> RunForecast::Remaining() const {
  std::vector<StageForecast> remaining;
  for (const std::string& stage : stages_) {
    if (finished_.count(stage)) continue;
    remaining.push_back({stage, Calibration(stage) * StageSeconds(stage, work_)});
  }
  return remaining;
}

std::string RunForecast::Describe() const {
  const std::vector<StageForecast> remaining = Remaining();
  if (remaining.empty()) return "";
  double total = 0.0;
  std::vector<std::string> parts;
  for (const StageForecast& f : remaining) {
    total += f.seconds;
    parts.push_back(fmt::format("{} {}", f.stage, ProgressBar::FormatDuration(f.seconds)));
  }
  return fmt::format("about {} left ({})", ProgressBar::FormatDuration(total),
                     fmt::join(parts, ", "));
}

}  // namespace densesfm
