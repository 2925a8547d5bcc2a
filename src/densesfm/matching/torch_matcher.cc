// The only translation unit of the library that includes LibTorch (slow to
// compile): loads a TorchScript dense matcher and turns its tensors into
// NetworkDirection for the shared post-processing in learned_matcher.cc.

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <ATen/Parallel.h>
#include <torch/script.h>

#include "densesfm/matching/learned_matcher.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

std::string FirstLine(const std::string& text) { return text.substr(0, text.find('\n')); }

std::string Shape(const torch::Tensor& t) {
  std::string s;
  for (int64_t d : t.sizes()) {
    if (!s.empty()) s.push_back('x');
    s.append(std::to_string(d));
  }
  return s;
}

torch::Tensor ToTensor(const cv::Mat& hwc) {
  // from_blob does not own the data: clone before hwc goes out of scope.
  return torch::from_blob(const_cast<float*>(hwc.ptr<float>()), {1, hwc.rows, hwc.cols, 3},
                          torch::kFloat)
      .permute({0, 3, 1, 2})
      .contiguous()
      .clone();
}

// (H, W) float tensor -> CV_32F; (2, H, W) -> CV_32FC2.
cv::Mat ToMat(const torch::Tensor& t) {
  const torch::Tensor c = t.dim() == 3 ? t.permute({1, 2, 0}).contiguous() : t.contiguous();
  const int rows = static_cast<int>(t.size(t.dim() - 2));
  const int cols = static_cast<int>(t.size(t.dim() - 1));
  cv::Mat m(rows, cols, t.dim() == 3 ? CV_32FC2 : CV_32F);
  std::memcpy(m.data, c.data_ptr<float>(), m.total() * m.elemSize());
  return m;
}

class TorchScriptMatcher : public DenseMatcher {
 public:
  TorchScriptMatcher(const std::filesystem::path& path, int num_threads)
      : path_(path.string()), config_(ReadLearnedMatcherConfig(path_ + ".json")) {
    // LibTorch defaults to one intra-op thread here.
    at::set_num_threads(std::max(1, num_threads));
    std::error_code ec;
    if (!std::filesystem::is_regular_file(path, ec)) {
      ThrowError("{}: TorchScript module not found", path_);
    }
    try {
      module_ = torch::jit::load(path_);
    } catch (const std::exception& e) {
      ThrowError("{}: cannot load TorchScript module ({})", path_, FirstLine(e.what()));
    }
    module_.eval();
  }

  DenseWarp Match(const MatchImage& a, const MatchImage& b) override {
    const torch::Tensor ta = ToTensor(PrepareNetworkInput(a.image, config_));
    const torch::Tensor tb = ToTensor(PrepareNetworkInput(b.image, config_));
    NetworkDirection ab, ba;
    try {
      torch::NoGradGuard no_grad;
      if (config_.symmetric) {
        std::vector<NetworkDirection> both = Run(ta, tb, 2);
        ab = std::move(both[0]);
        ba = std::move(both[1]);
      } else {
        ab = std::move(Run(ta, tb, 1)[0]);
        ba = std::move(Run(tb, ta, 1)[0]);
      }
    } catch (const Error&) {
      throw;
    } catch (const std::exception& e) {
      ThrowError("{}: forward failed ({})", path_, FirstLine(e.what()));
    }
    return PostprocessNetworkOutput(ab, ba, config_, a.OriginalSize(), b.OriginalSize());
  }

  float SampleThreshold() const override { return config_.sample_threshold; }

 private:
  // forward(a, b) -> (flow (N,2,H,W), certainty logits (N,1,H,W)
  // [, coarse certainty logits (N,1,h,w)]), N = batch.
  std::vector<NetworkDirection> Run(const torch::Tensor& a, const torch::Tensor& b, int batch) {
    const c10::IValue out = module_.forward({a, b});
    if (!out.isTuple())
      ThrowError("{}: forward must return a tuple (flow, certainty[, coarse])", path_);
    const auto& elements = out.toTuple()->elements();
    if (elements.size() < 2 || elements.size() > 3) {
      ThrowError("{}: forward returned {} outputs, expected 2 or 3", path_, elements.size());
    }
    const torch::Tensor flow = elements[0].toTensor().to(torch::kFloat);
    const torch::Tensor cert = elements[1].toTensor().to(torch::kFloat);
    if (flow.dim() != 4 || flow.size(0) != batch || flow.size(1) != 2) {
      ThrowError("{}: flow must have shape ({}, 2, H, W), got {}", path_, batch, Shape(flow));
    }
    if (cert.dim() != 4 || cert.size(0) != batch || cert.size(1) != 1 ||
        cert.size(2) != flow.size(2) || cert.size(3) != flow.size(3)) {
      ThrowError("{}: certainty must have shape ({}, 1, H, W) like the flow, got {}", path_, batch,
                 Shape(cert));
    }
    torch::Tensor coarse;
    if (elements.size() == 3) {
      coarse = elements[2].toTensor().to(torch::kFloat);
      if (coarse.dim() != 4 || coarse.size(0) != batch || coarse.size(1) != 1) {
        ThrowError("{}: coarse certainty must have shape ({}, 1, h, w)", path_, batch);
      }
    } else if (config_.attenuation > 0.f) {
      ThrowError("{}: sidecar asks for attenuation but forward has no coarse certainty", path_);
    }
    std::vector<NetworkDirection> result(batch);
    for (int k = 0; k < batch; ++k) {
      result[k].flow = ToMat(flow[k]);
      result[k].logits = ToMat(cert[k][0]);
      if (coarse.defined()) result[k].coarse_logits = ToMat(coarse[k][0]);
    }
    return result;
  }

  std::string path_;
  LearnedMatcherConfig config_;
  torch::jit::Module module_;
};

}  // namespace

bool HaveTorchMatcher() { return true; }

std::unique_ptr<DenseMatcher> CreateTorchScriptMatcher(const std::filesystem::path& model_path,
                                                       int num_threads) {
  return std::make_unique<TorchScriptMatcher>(model_path, num_threads);
}

}  // namespace densesfm
