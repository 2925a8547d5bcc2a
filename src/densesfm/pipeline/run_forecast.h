#pragma once
// A forecast of the time a reconstruct run still needs, for the log of long
// runs: each stage's expected wall time from the work known so far (pairs,
// matches, points, observations) and per-unit rates measured on the shared
// scenes (docs/BENCHMARKS.md, "Scale"). A later refinement iteration is
// scaled by how long the first took against its forecast.

#include <cstddef>
#include <map>
#include <string>
#include <vector>

namespace densesfm {

// What the forecast knows of the run; zero means not known yet.
struct RunWork {
  size_t images = 0;
  size_t pairs = 0;
  size_t matches = 0;        // Dense matches of all pairs.
  size_t points = 0;         // Of the model the last finished stage wrote.
  // Observations of the model the next refinement starts from, once it
  // exists (after extension, or after the initial SfM without it).
  size_t refinement_observations = 0;
  int threads = 2;
  int splatting_iterations = 200;
  size_t max_mapping_matches = 0;  // The mapper's match budget (0: none).
  size_t max_points = 0;           // The initial SfM's triangulated tracks (0: no cap).
};

struct StageForecast {
  std::string stage;
  double seconds = 0.0;
};

class RunForecast {
 public:
  // stages: the run's stage names in order (matches, initial, extended,
  // refined-1, ...).
  explicit RunForecast(std::vector<std::string> stages);

  RunWork& work() { return work_; }
  // A stage took `seconds` (a resumed stage is not counted, since its time
  // came from another run).
  void Finished(const std::string& stage, double seconds, bool resumed);
  // The stages not finished, each with its expected seconds.
  std::vector<StageForecast> Remaining() const;
  // "about 12m05s left (initial 8m00s, extended 1m30s, ...)", or "" when
  // nothing is left.
  std::string Describe() const;

  // Expected seconds of one stage from the work alone (no calibration).
  static double StageSeconds(const std::string& stage, const RunWork& work);

 private:
  double Calibration(const std::string& stage) const;

  std::vector<std::string> stages_;
  RunWork work_;
  std::map<std::string, double> finished_;         // Stage -> seconds taken.
  std::map<std::string, double> forecast_at_end_;  // Stage -> forecast when it ended.
};

}  // namespace densesfm
