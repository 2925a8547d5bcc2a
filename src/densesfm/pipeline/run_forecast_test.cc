#include "densesfm/pipeline/run_forecast.h"

#include <gtest/gtest.h>

namespace densesfm {
namespace {

const std::vector<std::string> kStages = {"matches", "initial", "extended", "refined-1",
                                          "refined-2"};

TEST(RunForecast, GrowsWithTheWorkAndShrinksWithThreads) {
  RunWork small;
  small.images = 20;
  small.pairs = 190;
  RunWork large = small;
  large.pairs = 1900;
  for (const std::string& stage : kStages) {
    EXPECT_GT(RunForecast::StageSeconds(stage, small), 0.0) << stage;
    EXPECT_GT(RunForecast::StageSeconds(stage, large), RunForecast::StageSeconds(stage, small))
        << stage;
  }
  RunWork four_threads = small;
  four_threads.threads = 4;
  EXPECT_LT(RunForecast::StageSeconds("matches", four_threads),
            RunForecast::StageSeconds("matches", small));
  // A match budget bounds the mapper's share.
  RunWork budget = large;
  budget.matches = 10'000'000;
  RunWork no_budget = budget;
  budget.max_mapping_matches = 1'000'000;
  EXPECT_LT(RunForecast::StageSeconds("initial", budget),
            RunForecast::StageSeconds("initial", no_budget));
  // So does the cap on triangulated points, for every later stage too.
  RunWork capped = no_budget;
  capped.max_points = 1'000'000;
  for (const char* stage : {"initial", "extended", "refined-1"}) {
    EXPECT_LT(RunForecast::StageSeconds(stage, capped), RunForecast::StageSeconds(stage, no_budget))
        << stage;
  }
  // The mapper's time per match grows with the images.
  RunWork more_images = budget;
  more_images.images = 200;
  EXPECT_GT(RunForecast::StageSeconds("initial", more_images),
            RunForecast::StageSeconds("initial", budget));
}

TEST(RunForecast, AFinishedRefinementCalibratesTheNext) {
  RunForecast forecast(kStages);
  forecast.work().images = 20;
  forecast.work().pairs = 190;
  EXPECT_EQ(forecast.Remaining().size(), 5u);
  const double initial_before = forecast.Remaining()[1].seconds;
  // Matching took twice its forecast: other kinds of stage keep theirs.
  forecast.Finished("matches", 2.0 * RunForecast::StageSeconds("matches", forecast.work()), false);
  std::vector<StageForecast> remaining = forecast.Remaining();
  ASSERT_EQ(remaining.size(), 4u);
  EXPECT_EQ(remaining[0].stage, "initial");
  EXPECT_NEAR(remaining[0].seconds, initial_before, 1e-9 * initial_before);
  EXPECT_NE(forecast.Describe().find("left (initial "), std::string::npos) << forecast.Describe();
  forecast.Finished("initial", 1.0, false);
  forecast.Finished("extended", 1.0, false);
  forecast.work().refinement_observations = 1'000'000;
  const double refine = RunForecast::StageSeconds("refined-1", forecast.work());
  // The first refinement took three times its forecast: so will the second.
  forecast.Finished("refined-1", 3.0 * refine, false);
  remaining = forecast.Remaining();
  ASSERT_EQ(remaining.size(), 1u);
  EXPECT_NEAR(remaining[0].seconds, 3.0 * refine, 1e-9 * refine);
  // A stage reused from an earlier run is done but calibrates nothing.
  RunForecast resumed(kStages);
  resumed.work() = forecast.work();
  resumed.Finished("refined-1", 1000.0, /*resumed=*/true);
  EXPECT_NEAR(resumed.Remaining().back().seconds, refine, 1e-9 * refine);
  forecast.Finished("refined-2", 1.0, false);
  EXPECT_TRUE(forecast.Remaining().empty());
  EXPECT_EQ(forecast.Describe(), "");
}

TEST(RunForecast, KnownModelReplacesTheGuess) {
  RunWork guessed;
  guessed.images = 30;
  guessed.pairs = 400;
  RunWork known = guessed;
  known.refinement_observations = 100;
  EXPECT_LT(RunForecast::StageSeconds("refined-1", known),
            RunForecast::StageSeconds("refined-1", guessed));
}

}  // namespace
}  // namespace densesfm
