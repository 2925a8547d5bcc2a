#include "densesfm/eval/observation_eval.h"

#include <gtest/gtest.h>

#include "densesfm/eval/eval_json.h"

namespace densesfm {
namespace {

constexpr double kPlaneDepth = 5.0;

// Four cameras 0.5 m apart along x, all looking down +z at the plane z = 5;
// one track per pixel grid point, each observation the exact projection.
struct PlaneScene {
  Reconstruction model;
  std::map<std::string, DepthMap> depth_maps;
};

PlaneScene MakePlaneScene() {
  PlaneScene scene;
  scene.model.AddCamera(Camera::Create(1, CameraModelId::kSimplePinhole, 100.0, 200, 200));
  const Camera& camera = scene.model.GetCamera(1);
  for (image_t id = 1; id <= 4; ++id) {
    Image image;
    image.image_id = id;
    image.name = "im" + std::to_string(id) + ".png";
    image.camera_id = 1;
    image.cam_from_world =
        Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(-0.5 * (id - 1), 0, 0));
    scene.model.AddImage(image);
    DepthMap map;
    map.width = map.height = 200;
    map.depth.assign(200 * 200, static_cast<float>(kPlaneDepth));
    scene.depth_maps["im" + std::to_string(id) + ".png"] = map;
  }
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d x(0.6 + 0.2 * k, 0.1 * k, kPlaneDepth);
    std::vector<TrackElement> track;
    for (image_t id = 1; id <= 4; ++id) {
      Image& image = scene.model.GetImage(id);
      Point2D p;
      camera.ProjectPoint(image.cam_from_world * x, &p.xy);
      image.points2D.push_back(p);
      track.push_back({id, static_cast<point2D_t>(image.points2D.size() - 1)});
    }
    scene.model.AddPoint3D(x, track);
  }
  return scene;
}

TEST(ObservationEval, ExactObservationsScoreZero) {
  const PlaneScene scene = MakePlaneScene();
  const ObservationEvaluation eval =
      EvaluateObservations(scene.model, scene.model, scene.depth_maps);
  EXPECT_EQ(eval.num_observations, 12u);
  EXPECT_EQ(eval.num_scored, 12u);
  EXPECT_NEAR(eval.mean_px, 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(eval.fraction_within[0], 1.0);
}

// One observation 1 px off: it scores 1 px against every partner, and the
// median keeps its partners at 0.
TEST(ObservationEval, AnOffsetObservationIsBlamedAlone) {
  PlaneScene scene = MakePlaneScene();
  const Reconstruction exact = scene.model;
  scene.model.GetImage(2).points2D[0].xy += Eigen::Vector2d(0.6, 0.8);
  const ObservationEvaluation eval = EvaluateObservations(scene.model, exact, scene.depth_maps);
  ASSERT_EQ(eval.num_scored, 12u);
  for (const ObservationError& e : eval.errors) {
    const bool offset = e.image_name == "im2.png" && e.point2D_idx == 0;
    EXPECT_NEAR(e.error_px, offset ? 1.0 : 0.0, 1e-6) << e.image_name << " " << e.point2D_idx;
  }
  EXPECT_NEAR(eval.fraction_within[0], 11.0 / 12.0, 1e-12);  // 0.5 px.
  EXPECT_NEAR(eval.fraction_within[1], 1.0, 1e-12);          // 1 px.

  const ObservationChange change =
      CompareObservations(EvaluateObservations(exact, exact, scene.depth_maps), eval);
  EXPECT_EQ(change.num_common, 12u);
  EXPECT_EQ(change.num_moved, 1u);
  EXPECT_EQ(change.num_worsened, 1u);
  EXPECT_EQ(change.num_improved, 0u);
  EXPECT_NEAR(change.mean_after_moved_px, 1.0, 1e-6);
  EXPECT_EQ(ToJson(change)["num_moved"], 1);
}

// A surface point hidden in a view (an occluder in its depth map) is not
// compared there; holes and depth edges are not lifted.
TEST(ObservationEval, HiddenPointsAndHolesAreNotScored) {
  PlaneScene scene = MakePlaneScene();
  const Eigen::Vector2d xy = scene.model.GetImage(3).points2D[0].xy;
  DepthMap& map = scene.depth_maps["im3.png"];
  for (int dy = -2; dy <= 2; ++dy) {
    for (int dx = -2; dx <= 2; ++dx) {
      map.depth[(static_cast<int>(xy.y()) + dy) * 200 + static_cast<int>(xy.x()) + dx] = 2.0f;
    }
  }
  scene.depth_maps["im4.png"].depth.assign(200 * 200, 0.0f);  // No surface at all.
  const ObservationEvaluation eval =
      EvaluateObservations(scene.model, scene.model, scene.depth_maps);
  // View 4 is never lifted nor visible; view 3's first point is hidden, and
  // its own lift lands on the occluder, which views 1 and 2 do not see.
  EXPECT_EQ(eval.num_scored, 2u + 3u + 3u);
  EXPECT_NEAR(eval.mean_px, 0.0, 1e-9);

  double z = 0.0;
  EXPECT_FALSE(map.Sample(xy + Eigen::Vector2d(2.5, 0.0), 0.02, &z));  // On the edge.
  EXPECT_TRUE(map.Sample(Eigen::Vector2d(10.2, 10.7), 0.02, &z));
  EXPECT_DOUBLE_EQ(z, kPlaneDepth);
  EXPECT_FALSE(map.Sample(Eigen::Vector2d(0.2, 10.0), 0.02, &z));  // Before the first centre.
}

}  // namespace
}  // namespace densesfm
