// Inputs found by reviewing the fuzz_gt_npz target's code paths: each must give
// one densesfm::Error instead of a wild read, a multi-GB allocation or a
// std::length_error.
#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "densesfm/gt/npz.h"
#include "densesfm/gt/test_util.h"
#include "densesfm/testing/testing.h"
#include "densesfm/util/error.h"

namespace densesfm {
namespace {

using gt_test::PutLE;

std::string Npy(const std::string& shape, const std::string& data) {
  std::string header = "{'descr': '<f8', 'fortran_order': False, 'shape': " + shape + ", }\n";
  std::string bytes("\x93NUMPY\x01\x00", 8);
  PutLE(&bytes, header.size(), 2);
  return bytes + header + data;
}

// One-entry zip. `declared_size` is the uncompressed size in the directory;
// `zip64_offset` puts the local-header offset into a zip64 extra field.
std::string OneEntryZip(const std::string& payload, int method, uint64_t declared_size,
                        std::optional<uint64_t> zip64_offset = std::nullopt) {
  const std::string name = "a.npy";
  std::string out;
  PutLE(&out, 0x04034b50, 4);
  PutLE(&out, 20, 2);
  PutLE(&out, 0, 2);
  PutLE(&out, method, 2);
  PutLE(&out, 0, 4);
  PutLE(&out, 0, 4);  // CRC (never reached).
  PutLE(&out, payload.size(), 4);
  PutLE(&out, declared_size, 4);
  PutLE(&out, name.size(), 2);
  PutLE(&out, 0, 2);
  out += name + payload;
  std::string extra;
  if (zip64_offset) {
    PutLE(&extra, 1, 2);
    PutLE(&extra, 8, 2);
    PutLE(&extra, *zip64_offset, 8);
  }
  std::string central;
  PutLE(&central, 0x02014b50, 4);
  PutLE(&central, 20, 2);
  PutLE(&central, 20, 2);
  PutLE(&central, 0, 2);
  PutLE(&central, method, 2);
  PutLE(&central, 0, 4);
  PutLE(&central, 0, 4);
  PutLE(&central, payload.size(), 4);
  PutLE(&central, declared_size, 4);
  PutLE(&central, name.size(), 2);
  PutLE(&central, extra.size(), 2);
  PutLE(&central, 0, 2);
  PutLE(&central, 0, 2);
  PutLE(&central, 0, 2);
  PutLE(&central, 0, 4);
  PutLE(&central, zip64_offset ? 0xFFFFFFFFu : 0, 4);
  central += name + extra;
  const uint64_t cd_offset = out.size();
  out += central;
  PutLE(&out, 0x06054b50, 4);
  PutLE(&out, 0, 4);
  PutLE(&out, 1, 2);
  PutLE(&out, 1, 2);
  PutLE(&out, central.size(), 4);
  PutLE(&out, cd_offset, 4);
  PutLE(&out, 0, 2);
  return out;
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(GtNpzRegression, ShapeWhoseProductOverflowsIsAnError) {
  // (2^61 + 1) * 8 bytes wraps to 8, which the 8 data bytes would satisfy.
  const std::string bytes = Npy("(2305843009213693953,)", std::string(8, '\0'));
  EXPECT_EQ(ErrorOf([&] { ParseNpy(bytes, "a.npy"); }), "a.npy: .npy shape too large");
  // A zero dimension after a huge one is a valid empty array.
  EXPECT_TRUE(ParseNpy(Npy("(2305843009213693953, 0)", ""), "b.npy").data.empty());
}

// fuzz_gt_npz: a header ending in "'shape':" plus blanks indexed header[npos];
// one ending in "'fortran_order':" threw std::out_of_range.
TEST(GtNpzRegression, KeyWithoutValueIsAnError) {
  auto header_only = [](const std::string& header) {
    std::string bytes("\x93NUMPY\x01\x00", 8);
    PutLE(&bytes, header.size(), 2);
    return bytes + header;
  };
  EXPECT_EQ(ErrorOf([&] {
              ParseNpy(header_only("{'descr': '<f8', 'fortran_order': False, 'shape':   "), "a");
            }),
            "a: malformed .npy shape");
  EXPECT_EQ(ErrorOf([&] { ParseNpy(header_only("{'descr': '<f8', 'fortran_order':  "), "b"); }),
            "b: malformed .npy header");
}

TEST(GtNpzRegression, LocalHeaderOffsetNearUint64MaxIsAnError) {
  const auto path = testing::MakeScratchDir() / "wrap.npz";
  gt_test::WriteText(path, OneEntryZip("x", 0, 1, 0xFFFFFFFFFFFFFFF0ull));
  EXPECT_EQ(ErrorOf([&] { ReadZipArchive(path); }),
            path.string() + ": corrupt zip local header for 'a.npy'");
}

TEST(GtNpzRegression, DeclaredInflatedSizeBeyondDeflateRatioIsAnError) {
  // 4 GB claimed from 2 bytes: deflate expands at most ~1032x, so refuse
  // before allocating the output.
  const auto path = testing::MakeScratchDir() / "bomb.npz";
  gt_test::WriteText(path, OneEntryZip(std::string("\x03\x00", 2), 8, 0xFFFFFFF0u));
  EXPECT_EQ(ErrorOf([&] { ReadZipArchive(path); }),
            path.string() + ":a.npy: declared size 4294967280 impossible for 2 deflated bytes");
}

}  // namespace
}  // namespace densesfm
