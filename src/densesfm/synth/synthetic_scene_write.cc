// Kept apart from synthetic_scene.cc so that rendering alone does not need
// the io writers at link time.

#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "densesfm/io/colmap_model.h"
#include "densesfm/io/ply.h"
#include "densesfm/synth/depth_map.h"
#include "densesfm/synth/synthetic_scene.h"
#include "densesfm/util/atomic_file.h"
#include "densesfm/util/error.h"

namespace densesfm {

void SyntheticScene::Write(const std::filesystem::path& dir) const {
  CreateDirectories(dir / "images");
  CreateDirectories(dir / "depth");
  CreateDirectories(dir / "sparse");
  for (const SyntheticView& view : views_) {
    const std::string& name = model_.GetImage(view.image_id).name;
    const std::filesystem::path image_path = dir / "images" / name;
    std::vector<uchar> png;
    if (!cv::imencode(".png", view.image, png)) {
      ThrowError("{}: cannot encode PNG", image_path.string());
    }
    WriteFileAtomically(image_path, std::string(png.begin(), png.end()));
    WriteColmapDepthMap(dir / "depth" / (name + ".bin"), view.depth);
  }
  WriteColmapModel(model_, dir / "sparse", ModelFormat::kText);
  WritePly(dir / "gt-points.ply", gt_points_);
}

}  // namespace densesfm
