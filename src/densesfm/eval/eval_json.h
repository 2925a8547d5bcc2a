#pragma once
// JSON forms of the evaluation results (for `densesfm evaluate --json` and
// scripts). Non-finite numbers (unregistered pairs) become null.

#include <nlohmann/json.hpp>

#include "densesfm/eval/intrinsics_eval.h"
#include "densesfm/eval/model_stats.h"
#include "densesfm/eval/observation_eval.h"
#include "densesfm/eval/point_cloud_eval.h"
#include "densesfm/eval/pose_auc.h"

namespace densesfm {

// `gt` names the pair images; per-pair errors are included when
// `include_pairs` is set.
nlohmann::json ToJson(const PoseEvaluation& evaluation, const Reconstruction& gt,
                      bool include_pairs = true);
nlohmann::json ToJson(const PointCloudEvaluation& evaluation);
nlohmann::json ToJson(const ModelStatistics& stats);
nlohmann::json ToJson(const ObservationEvaluation& evaluation);
nlohmann::json ToJson(const ObservationChange& change);
nlohmann::json ToJson(const std::vector<CameraIntrinsicsError>& errors);

}  // namespace densesfm
